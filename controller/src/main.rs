//! `controller`: serve the QC tracker behind the GSM on a UDP port.

use anyhow::Context;
use clap::Parser;
use shell::cli::ScenarioArgs;
use shell::exit::config_err;
use std::net::SocketAddr;
use std::process::ExitCode;

/// The iSpace controller: Quadratic Curve path tracking behind the Gain Scheduler Middleware.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    /// Address to listen on (port 0 picks a free port; the bound address is printed as
    /// `listening on ADDR` on stdout).
    #[arg(long, default_value = "127.0.0.1:7000")]
    listen: SocketAddr,
    /// Write the report JSON here on shutdown.
    #[arg(long)]
    report_json: Option<std::path::PathBuf>,
    /// Record every session's decisions (the GSM's state) and datagrams as MCAP here
    /// (ROS 2 messages; docs/RECORDING.md).
    #[arg(long)]
    mcap: Option<std::path::PathBuf>,
    #[command(flatten)]
    live: recording::live_args::LiveArgs,
    /// Do not ask the kernel to keep CPUs out of deep idle states while running
    /// (`/dev/cpu_dma_latency` at 0 µs; see docs/PERFORMANCE.md).
    #[arg(long)]
    no_pm_qos: bool,
    /// Ask for `SCHED_FIFO` for the I/O thread (priority 5, below the proxy's datapath;
    /// without permission it logs one line and goes on). Off by default: measured here, it
    /// spares a datagram the wait behind an ordinary process's time slice, but an
    /// overloaded real-time controller starves the other processes on the machine
    /// (docs/PERFORMANCE.md).
    #[arg(long)]
    realtime: bool,
    /// Do not keep the kernel's UDP path warm while idle (by default a thread sends one
    /// byte through a private loopback socket every millisecond without traffic, so the
    /// next sensor packet does not meet a cold path; docs/PERFORMANCE.md, "The cold path").
    #[arg(long)]
    no_keep_warm: bool,
    /// A documented flaw, for the conformance tester's mutation matrix only
    /// (docs/PROTOCOL.md §18).
    #[arg(long, hide = true, value_enum)]
    fault: Option<controller::fault::Fault>,
    #[command(flatten)]
    scenario: ScenarioArgs,
}

fn main() -> ExitCode {
    shell::init_tracing();
    let cli = match shell::exit::parse_cli::<Cli>("controller") {
        Ok(c) => c,
        Err(code) => return code,
    };
    shell::exit::report("controller", real_main(cli))
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    let resolved = cli.scenario.resolve_endpoint()?;
    let cfg = resolved.controller_config();
    let key = resolved.key.clone();
    let scenario = &resolved.scenario;
    if let Some(p) = &cli.report_json {
        shell::out::write(p, b"{}")
            .map_err(|e| config_err(format!("--report-json {}", p.display()), e))?;
    }
    if let Some(p) = &cli.mcap {
        // Fail now, not when serving starts, if the recording cannot be written.
        shell::out::write(p, b"").map_err(|e| config_err(format!("--mcap {}", p.display()), e))?;
    }
    let _pm_qos = shell::pm_qos::hold_unless(cli.no_pm_qos, "controller");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let report = rt.block_on(async {
        // Handlers first: a SIGTERM right after `listening on` must still stop us cleanly.
        let shutdown = shell::signal::shutdown();
        let socket = tokio::net::UdpSocket::bind(cli.listen)
            .await
            .map_err(|e| config_err(format!("--listen {}", cli.listen), e))?;
        let local = socket.local_addr()?;
        if key.is_none() && !local.ip().is_loopback() {
            tracing::warn!(%local, "no --key-file: any host can feed this controller");
        }
        println!("listening on {local}");
        use std::io::Write;
        std::io::stdout().flush()?;
        tracing::info!(%local, path = cfg.path.name(), middleware = %scenario.controller.middleware,
            gain_table = %scenario.controller.gain_table, "controller started");
        let opts = controller::ServeOptions {
            key,
            realtime: cli.realtime,
            keep_warm: !cli.no_keep_warm,
            fault: cli.fault,
            record: (cli.mcap.is_some() || cli.live.live.is_some()).then(|| controller::RecordTo {
                file: cli.mcap.clone(),
                live: cli.live.live,
                live_origins: cli.live.live_origin.clone(),
                scenario_toml: resolved.scenario.to_toml(),
            }),
        };
        controller::run_with(socket, cfg, opts, shutdown).await
    })?;
    tracing::info!(
        received = report.counters.received,
        replies = report.counters.replies,
        dropped = report.counters.drops.total(),
        arrival_to_send_p99_us = report.arrival_to_send.p99 * 1e6,
        handling_p99_us = report.handling.p99 * 1e6,
        "controller stopped"
    );
    if let Some(p) = &cli.report_json {
        // The report, and the scenario this controller ran, as it understood it.
        let mut v = serde_json::to_value(&report)?;
        if let serde_json::Value::Object(m) = &mut v {
            m.insert("scenario".into(), serde_json::to_value(&resolved.scenario)?);
        }
        shell::out::write(p, serde_json::to_string_pretty(&v)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

#[cfg(test)]
#[test]
fn no_two_flags_clash() {
    shell::cli::assert_no_flag_clashes::<Cli>();
}
