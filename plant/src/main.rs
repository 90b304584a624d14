//! `plant`: run the UGV in real time against a controller (or a proxy in front of one).

use anyhow::Context;
use clap::Parser;
use common::plant_core::PlantSession;
use shell::cli::ScenarioArgs;
use shell::exit::config_err;
use std::io::Write;
use std::net::SocketAddr;
use std::process::ExitCode;

/// The UGV plant of the iSpace loop: samples its pose every period, sends it, applies each
/// command the instant it arrives.
#[derive(Parser, Debug)]
#[command(
    version,
    about,
    after_help = "Exit codes: 0 the robot reached the goal (or the run was stopped by SIGINT or \
SIGTERM), 3 the run ended without reaching it (time cap, watchdog, no command; the summary's \
\"completed\" and \"reason\" say which), 2 bad configuration, 1 any other failure."
)]
struct Cli {
    /// Controller (or proxy) address, HOST:PORT.
    #[arg(long)]
    controller: String,
    /// Local address to bind.
    #[arg(long, default_value = "0.0.0.0:0")]
    bind: SocketAddr,
    /// Plant id carried in every packet.
    #[arg(long, default_value_t = 1)]
    id: u32,
    /// Session epoch (default: the wall clock in nanoseconds, so a restarted plant starts a
    /// higher epoch; docs/PROTOCOL.md, "Sessions and epochs").
    #[arg(long)]
    epoch: Option<u64>,
    /// Write the ground-truth trajectory CSV here.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
    /// Record the run as MCAP here (ROS 2 messages; docs/RECORDING.md).
    #[arg(long)]
    mcap: Option<std::path::PathBuf>,
    #[command(flatten)]
    live: recording::live_args::LiveArgs,
    /// Write the run summary JSON here.
    #[arg(long)]
    summary_json: Option<std::path::PathBuf>,
    /// Print `progress {json}` lines on stdout every this many seconds.
    #[arg(long)]
    progress: Option<f64>,
    /// Sampling timer: `precise` (timerfd, then a short spin; the default for one plant) or
    /// `tokio` (1 ms wheel; the default for a fleet).
    #[arg(long)]
    timer: Option<String>,
    /// Spin margin of the precise timer (us).
    #[arg(long, default_value_t = plant::DEFAULT_SPIN.as_micros() as u64)]
    spin_us: u64,
    /// Do not warm the kernel's UDP path (one byte through a private loopback socket) before
    /// a tick that sends a sample (see docs/PERFORMANCE.md, "The cold path").
    #[arg(long)]
    no_warm_up: bool,
    /// A documented flaw, for the conformance tester's mutation matrix only
    /// (docs/PROTOCOL.md §18).
    #[arg(long, hide = true, value_enum)]
    fault: Option<plant::fault::Fault>,
    /// Do not ask the kernel to keep CPUs out of deep idle states while running
    /// (`/dev/cpu_dma_latency` at 0 µs; see docs/PERFORMANCE.md).
    #[arg(long)]
    no_pm_qos: bool,
    /// Run N plants in this process (ids `--id` .. `--id`+N-1), one socket each unless
    /// `--fleet-sockets` is given; the summary JSON is the fleet's. The one-socket-per-plant
    /// fleet uses the `tokio` timer unless `--timer` is given.
    #[arg(long)]
    fleet: Option<usize>,
    /// Worker threads of the fleet (default: one per core).
    #[arg(long)]
    fleet_threads: Option<usize>,
    /// Delay between starting consecutive fleet plants (us).
    #[arg(long, default_value_t = 10)]
    fleet_stagger_us: u64,
    /// Serve the fleet over K shared sockets, one worker thread each, with batched
    /// `recvmmsg`/`sendmmsg` (default: one socket per plant, on tokio tasks).
    #[arg(long)]
    fleet_sockets: Option<usize>,
    /// Drive a ROS 2 robot over DDS (odometry in, Twist out; docs/ROS2.md) instead of the
    /// simulated one; `--robot` gives its wheel geometry.
    #[arg(long)]
    ros2: bool,
    /// With --ros2: odometry older than this stops the robot (s).
    #[arg(long, default_value_t = 0.5)]
    odom_max_age: f64,
    /// With --ros2: wait this long for the first odometry (s).
    #[arg(long, default_value_t = 10.0)]
    odom_wait: f64,
    #[command(flatten)]
    ros: ros2::Ros2Args,
    #[command(flatten)]
    scenario: ScenarioArgs,
}

fn main() -> ExitCode {
    shell::init_tracing();
    let cli = match shell::exit::parse_cli::<Cli>("plant") {
        Ok(c) => c,
        Err(code) => return code,
    };
    shell::exit::report("plant", real_main(cli))
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    if let Some(f) = cli.fault {
        plant::fault::set(f);
    }
    check_modes(&cli)?;
    let resolved = cli.scenario.resolve_endpoint()?;
    let path = (*resolved.path).clone();
    let robot = resolved.robot.clone();
    let controller = resolve(&cli.controller)?;
    let mut core = resolved.plant_config(&common::baseline::weights(&resolved));
    core.plant_id = cli.id;
    core.epoch = cli.epoch.unwrap_or_else(default_epoch);
    plant::fault::configure(&mut core);
    let csv: Option<Box<dyn Write + Send>> = match &cli.csv {
        Some(p) => Some(Box::new(std::io::BufWriter::new(
            shell::out::create(p).map_err(|e| config_err(format!("--csv {}", p.display()), e))?,
        ))),
        None => None,
    };
    if let Some(p) = &cli.summary_json {
        // Fail now, not after the run, if the summary cannot be written.
        shell::out::write(p, b"{}")
            .map_err(|e| config_err(format!("--summary-json {}", p.display()), e))?;
    }
    let timer = timer_mode(&cli)?;
    let _pm_qos = shell::pm_qos::hold_unless(cli.no_pm_qos, "plant");
    if let Some(n) = cli.fleet {
        let fleet = plant::fleet::FleetRun {
            n,
            template: core,
            robot,
            path,
            controller,
            bind_ip: cli.bind.ip(),
            timer,
            stagger: std::time::Duration::from_micros(cli.fleet_stagger_us),
            sockets: cli.fleet_sockets,
            warm_up: !cli.no_warm_up,
        };
        return run_fleet(&cli, fleet);
    }
    if cli.ros2 {
        check_ros2(&cli, &core)?;
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    // The ROS 2 robot (a zero twist at once, then its first odometry), before the session.
    let ros2 = match cli.ros2 {
        true => Some(plant::ros2_robot::Ros2Robot::connect(
            &cli.ros,
            &robot,
            cli.odom_max_age,
            std::time::Duration::from_secs_f64(cli.odom_wait),
        )?),
        false => None,
    };
    let wall = std::time::Instant::now();
    let run = plant::PlantRun {
        core,
        robot,
        path,
        controller,
        csv,
        progress_every: cli.progress,
        timer,
        warm_up: !cli.no_warm_up,
        mcap: (cli.mcap.is_some() || cli.live.live.is_some()).then(|| plant::record::McapOut {
            file: cli.mcap.clone(),
            live: cli.live.live,
            live_origins: cli.live.live_origin.clone(),
            scenario_toml: resolved.scenario.to_toml(),
        }),
    };
    let (summary, timing, bridge) = rt.block_on(serve(&cli, run, ros2))?;
    report(&cli, &resolved, summary, &timing, bridge, wall)
}

/// One plant's session on `cli.bind`: the simulated robot's, or the ROS 2 robot's.
async fn serve(
    cli: &Cli,
    run: plant::PlantRun,
    ros2: Option<plant::ros2_robot::Ros2Robot>,
) -> anyhow::Result<(
    common::plant_core::PlantSummary,
    plant::PlantTiming,
    Option<plant::ros2_robot::BridgeCounters>,
)> {
    let shutdown = shell::signal::shutdown();
    let socket = tokio::net::UdpSocket::bind(cli.bind)
        .await
        .map_err(|e| config_err(format!("--bind {}", cli.bind), e))?;
    if run.core.key.is_none() && !cli.bind.ip().is_loopback() {
        tracing::warn!(
            bind = %cli.bind,
            "no --key-file: any host that can reach this port can command the robot"
        );
    }
    tracing::info!(local = %socket.local_addr()?, controller = %run.controller, path = run.path.name(), "plant started");
    match ros2 {
        Some(robot) => {
            let clock = robot.clock();
            let core = PlantSession::with_robot(run.core.clone(), robot, run.path.clone());
            let (core, timing) = plant::run_session(socket, run, core, clock, shutdown).await?;
            Ok::<_, anyhow::Error>((core.summary(), timing, Some(core.robot().counters())))
        }
        None => {
            let (summary, timing) = plant::run_timed(socket, run, shutdown).await?;
            Ok((summary, timing, None))
        }
    }
}

/// The flags that exclude each other, and the recording's file, checked before anything
/// runs.
fn check_modes(cli: &Cli) -> anyhow::Result<()> {
    if cli.fleet.is_some() && cli.ros2 {
        return Err(config_err(
            "--ros2",
            "not available with --fleet (one ROS 2 robot per plant)",
        ));
    }
    if cli.fleet.is_some() && cli.csv.is_some() {
        return Err(config_err(
            "--csv",
            "not available with --fleet (one summary for the fleet)",
        ));
    }
    if cli.fleet.is_some() && (cli.mcap.is_some() || cli.live.live.is_some()) {
        return Err(config_err("--mcap/--live", "not available with --fleet"));
    }
    if let Some(p) = &cli.mcap {
        // Fail now, not when the run starts, if the recording cannot be written.
        shell::out::write(p, b"").map_err(|e| config_err(format!("--mcap {}", p.display()), e))?;
    }
    Ok(())
}

/// The sampling timer `--timer` chooses (by default precise, tokio's for a fleet).
fn timer_mode(cli: &Cli) -> anyhow::Result<plant::TimerMode> {
    let default_timer = if cli.fleet.is_some() {
        "tokio"
    } else {
        "precise"
    };
    let timer = match cli.timer.as_deref().unwrap_or(default_timer) {
        "precise" => plant::TimerMode::Precise {
            spin: std::time::Duration::from_micros(cli.spin_us),
        },
        "tokio" => plant::TimerMode::Tokio,
        other => {
            return Err(config_err(
                format!("--timer {other}"),
                "expected precise or tokio",
            ))
        }
    };
    Ok(timer)
}

/// `--fleet`: the fleet's plants on every core, its summary written.
fn run_fleet(cli: &Cli, fleet: plant::fleet::FleetRun) -> anyhow::Result<()> {
    if cli.fleet_sockets.is_some_and(|k| k == 0 || k > fleet.n) {
        return Err(config_err(
            format!("--fleet-sockets {}", cli.fleet_sockets.unwrap_or(0)),
            "expected 1 to N (the number of plants) sockets",
        ));
    }
    if fleet.n == 0 || fleet.n > 100_000 {
        return Err(config_err(
            format!("--fleet {}", fleet.n),
            "expected 1 to 100000 plants",
        ));
    }
    // The fleet's plants are independent tasks: spread them over every core.
    let threads = cli
        .fleet_threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let mt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(threads.max(1))
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let shutdown = {
        let _in_runtime = mt.enter();
        shell::signal::shutdown()
    };
    let summary = mt.block_on(plant::fleet::run_fleet(fleet, shutdown))?;
    tracing::info!(
        plants = summary.plants,
        samples = summary.samples,
        applied = summary.commands_applied,
        resends = summary.resends,
        "fleet finished, robots stopped"
    );
    if let Some(p) = &cli.summary_json {
        let text = serde_json::to_string(&summary)?;
        shell::out::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// The ROS 2 bridge's own settings.
fn check_ros2(cli: &Cli, core: &common::plant_core::PlantConfig) -> anyhow::Result<()> {
    cli.ros.validate()?;
    if core.noise_seed.is_some() {
        tracing::warn!("--noise is the simulated camera's: a ROS 2 robot reports its own odometry");
    }
    if !(cli.odom_max_age.is_finite() && cli.odom_max_age > 0.0) {
        return Err(config_err(
            format!("--odom-max-age {}", cli.odom_max_age),
            "expected a positive number of seconds",
        ));
    }
    if !(cli.odom_wait.is_finite() && cli.odom_wait >= 0.0) {
        return Err(config_err(
            format!("--odom-wait {}", cli.odom_wait),
            "expected a non-negative number of seconds",
        ));
    }
    Ok(())
}

/// Log the run's outcome and write `--summary-json`: the core's summary, the outcome,
/// the real-time figures, the bridge's counters and the scenario.
fn report(
    cli: &Cli,
    resolved: &common::scenario::Resolved,
    summary: common::plant_core::PlantSummary,
    timing: &plant::PlantTiming,
    bridge: Option<plant::ros2_robot::BridgeCounters>,
    wall: std::time::Instant,
) -> anyhow::Result<()> {
    let mut summary = summary;
    summary.middleware = resolved.scenario.controller.middleware.to_string();
    summary.rtt_model = resolved.scenario.network.rtt_label();
    let mut v = serde_json::to_value(&summary)?;
    let outcome = shell::outcome::of(&v, shell::outcome::Limits::of(&resolved.scenario));
    outcome.insert_into(&mut v);
    tracing::info!(
        reached_goal = summary.reached_goal,
        reason = outcome.reason.as_str(),
        j1 = summary.j1,
        j2 = summary.j2,
        j = summary.j,
        samples = summary.samples,
        "plant finished, robot stopped"
    );
    tracing::info!(
        timer = %timing.timer,
        tick_late_p99_us = timing.tick_late_p99_s * 1e6,
        cmd_latency_p99_us = timing.cmd_latency_p99_s * 1e6,
        "sampling precision"
    );
    if let Some(p) = &cli.summary_json {
        // The core's summary, its outcome, the real-time figures and the scenario.
        let file = plant::report::SummaryFile {
            summary,
            process: plant::report::ProcessFigures {
                timing: timing.clone(),
                cpu_s: plant::process_cpu_s(),
                wall_s: wall.elapsed().as_secs_f64(),
                ros2: bridge,
            },
            scenario: resolved.scenario.clone(),
        };
        let mut v = serde_json::to_value(&file)?;
        outcome.insert_into(&mut v);
        let text = serde_json::to_string_pretty(&v)?;
        shell::out::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    if outcome.missed() {
        return Err(shell::exit::Incomplete(outcome.detail).into());
    }
    Ok(())
}

fn resolve(s: &str) -> anyhow::Result<SocketAddr> {
    use std::net::ToSocketAddrs;
    s.to_socket_addrs()
        .map_err(|e| config_err(format!("--controller {s}"), e))?
        .next()
        .ok_or_else(|| config_err(format!("--controller {s}"), "resolves to no address"))
}

/// Wall-clock nanoseconds: a restarted plant gets a higher epoch than its predecessor
/// (an authenticated controller accepts only rising epochs).
fn default_epoch() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    nanos.max(1)
}

#[cfg(test)]
#[test]
fn no_two_flags_clash() {
    shell::cli::assert_no_flag_clashes::<Cli>();
}
