//! `plant`: run the UGV in real time against a controller (or a proxy in front of one).

use anyhow::Context;
use clap::Parser;
use common::cost::CostWeights;
use common::plant_core::{PlantConfig, DEFAULT_WEIGHTS};
use shell::exit::config_err;
use std::io::Write;
use std::net::SocketAddr;
use std::process::ExitCode;

/// The UGV plant of the iSpace loop: samples its pose every period, sends it, applies each
/// command the instant it arrives.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    /// Controller (or proxy) address, HOST:PORT.
    #[arg(long)]
    controller: String,
    /// Local address to bind.
    #[arg(long, default_value = "0.0.0.0:0")]
    bind: SocketAddr,
    /// Sampling period T (s).
    #[arg(long, default_value_t = 0.010)]
    period: f64,
    /// Path the ground truth is scored against and the robot starts on: builtin name
    /// (ispace, turn90, halfcircle) or a path file.
    #[arg(long, default_value = "ispace")]
    path: String,
    /// Robot parameters: `ana2` or a robot TOML file.
    #[arg(long)]
    robot: Option<String>,
    /// Plant id carried in every packet.
    #[arg(long, default_value_t = 1)]
    id: u32,
    /// Session epoch (default: derived from the time and the process id).
    #[arg(long)]
    epoch: Option<u64>,
    /// Stop the robot when no command has been applied for this long (s).
    #[arg(long, default_value_t = 1.0)]
    watchdog: f64,
    /// Resend timeout before any RTT is known (s); after the first RTT it is derived from
    /// the measured RTTs (srtt + 4 rttvar, at least 1.25 srtt, within 50 ms..1 s).
    #[arg(long, default_value_t = 1.0)]
    resend_initial: f64,
    /// Give up after this long (s).
    #[arg(long, default_value_t = 300.0)]
    max_time: f64,
    /// Arrival radius at the end of the path (m).
    #[arg(long, default_value_t = 0.05)]
    goal_radius: f64,
    /// Add the iSpace camera noise to the measured pose, seeded.
    #[arg(long)]
    noise_seed: Option<u64>,
    /// Cost weights `w1,w2` for J (default: normalised on the builtin path).
    #[arg(long)]
    weights: Option<String>,
    /// Write the ground-truth trajectory CSV here.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
    /// Write the run summary JSON here.
    #[arg(long)]
    summary_json: Option<std::path::PathBuf>,
    /// Print `progress {json}` lines on stdout every this many seconds.
    #[arg(long)]
    progress: Option<f64>,
    /// Label recorded in the summary: the controller's middleware.
    #[arg(long, default_value = "")]
    middleware_label: String,
    /// Label recorded in the summary: the network's RTT model.
    #[arg(long, default_value = "")]
    rtt_label: String,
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
    /// Shared key file: authenticate every packet with HMAC-SHA256 (the controller needs
    /// the same file).
    #[arg(long)]
    key_file: Option<std::path::PathBuf>,
}

fn main() -> ExitCode {
    shell::init_tracing();
    let cli = match shell::exit::parse_cli::<Cli>("plant") {
        Ok(c) => c,
        Err(code) => return code,
    };
    shell::exit::report("plant", real_main(cli))
}

fn parse_weights(s: &str) -> anyhow::Result<CostWeights> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| config_err(format!("--weights {s}"), e))?;
    match parts[..] {
        [w1, w2] if w1.is_finite() && w2.is_finite() && w1 >= 0.0 && w2 >= 0.0 => {
            Ok(CostWeights { w1, w2 })
        }
        _ => Err(config_err(
            format!("--weights {s}"),
            "expected two non-negative numbers w1,w2",
        )),
    }
}

fn positive(name: &str, v: f64) -> anyhow::Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(config_err(name, format!("{v} must be a positive number")))
    }
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    if cli.fleet.is_some() && cli.csv.is_some() {
        return Err(config_err(
            "--csv",
            "not available with --fleet (one summary for the fleet)",
        ));
    }
    let path = shell::load::path(&cli.path)?;
    let robot = shell::load::robot(cli.robot.as_deref())?;
    let controller = resolve(&cli.controller)?;
    let weights = match &cli.weights {
        Some(s) => parse_weights(s)?,
        None => DEFAULT_WEIGHTS,
    };
    let period = positive("--period", cli.period)?;
    if period > 1.0 {
        return Err(config_err(
            "--period",
            format!("{period} s is longer than 1 s"),
        ));
    }
    let key = cli.key_file.as_deref().map(shell::load::key).transpose()?;
    let core = PlantConfig {
        key,
        plant_id: cli.id,
        epoch: cli.epoch.unwrap_or_else(default_epoch),
        period,
        watchdog: positive("--watchdog", cli.watchdog)?,
        rto_initial: positive("--resend-initial", cli.resend_initial)?,
        max_time: positive("--max-time", cli.max_time)?,
        goal_radius: positive("--goal-radius", cli.goal_radius)?,
        noise_seed: cli.noise_seed,
        weights,
        ..PlantConfig::default()
    };
    let csv: Option<Box<dyn Write + Send>> = match &cli.csv {
        Some(p) => Some(Box::new(std::io::BufWriter::new(
            std::fs::File::create(p)
                .map_err(|e| config_err(format!("--csv {}", p.display()), e))?,
        ))),
        None => None,
    };
    if let Some(p) = &cli.summary_json {
        // Fail now, not after the run, if the summary cannot be written.
        std::fs::write(p, b"{}")
            .map_err(|e| config_err(format!("--summary-json {}", p.display()), e))?;
    }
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
    let _pm_qos = shell::pm_qos::hold_unless(cli.no_pm_qos, "plant");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    if let Some(n) = cli.fleet {
        if cli.fleet_sockets.is_some_and(|k| k == 0 || k > n) {
            return Err(config_err(
                format!("--fleet-sockets {}", cli.fleet_sockets.unwrap_or(0)),
                "expected 1 to N (the number of plants) sockets",
            ));
        }
        if n == 0 || n > 100_000 {
            return Err(config_err(
                format!("--fleet {n}"),
                "expected 1 to 100000 plants",
            ));
        }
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
        // The fleet's plants are independent tasks: spread them over every core.
        let threads = cli
            .fleet_threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let mt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(threads.max(1))
            .enable_all()
            .build()
            .context("tokio runtime")?;
        drop(rt);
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
            std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
        }
        return Ok(());
    }
    let wall = std::time::Instant::now();
    let (mut summary, timing) = rt.block_on(async {
        let shutdown = shell::signal::shutdown();
        let socket = tokio::net::UdpSocket::bind(cli.bind)
            .await
            .map_err(|e| config_err(format!("--bind {}", cli.bind), e))?;
        if core.key.is_none() && !cli.bind.ip().is_loopback() {
            tracing::warn!(
                bind = %cli.bind,
                "no --key-file: any host that can reach this port can command the robot"
            );
        }
        tracing::info!(local = %socket.local_addr()?, %controller, path = path.name(), "plant started");
        let run = plant::PlantRun {
            core,
            robot,
            path,
            controller,
            csv,
            progress_every: cli.progress,
            timer,
            warm_up: !cli.no_warm_up,
        };
        plant::run_timed(socket, run, shutdown).await
    })?;
    summary.middleware = cli.middleware_label;
    summary.rtt_model = cli.rtt_label;
    tracing::info!(
        reached_goal = summary.reached_goal,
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
        // The core's summary plus the real-time figures (tick_late_*, cmd_latency_*, cpu).
        let mut v = serde_json::to_value(&summary)?;
        if let (serde_json::Value::Object(m), serde_json::Value::Object(t)) =
            (&mut v, serde_json::to_value(&timing)?)
        {
            m.extend(t);
            m.insert("cpu_s".into(), plant::process_cpu_s().into());
            m.insert("wall_s".into(), wall.elapsed().as_secs_f64().into());
        }
        let text = serde_json::to_string_pretty(&v)?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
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
