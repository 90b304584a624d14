//! `controller`: serve the QC tracker behind the GSM on a UDP port.

use anyhow::Context;
use clap::Parser;
use common::controller_core::ControllerConfig;
use shell::exit::config_err;
use shell::options::ControllerArgs;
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
    #[command(flatten)]
    opts: ControllerArgs,
    /// Most plants served at once.
    #[arg(long, default_value_t = 4096)]
    max_sessions: usize,
    /// Forget a plant unheard-of for this long (s).
    #[arg(long, default_value_t = 30.0)]
    session_idle: f64,
    /// Write the report JSON here on shutdown.
    #[arg(long)]
    report_json: Option<std::path::PathBuf>,
    /// Shared key file: authenticate every packet with HMAC-SHA256 (the plants need the
    /// same file).
    #[arg(long)]
    key_file: Option<std::path::PathBuf>,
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
}

fn main() -> ExitCode {
    shell::init_tracing();
    let cli = match shell::exit::parse_cli::<Cli>("controller") {
        Ok(c) => c,
        Err(code) => return code,
    };
    shell::exit::report("controller", real_main(cli))
}

fn config(cli: &Cli) -> anyhow::Result<ControllerConfig> {
    let mut cfg = cli.opts.build()?;
    if cli.max_sessions == 0 {
        return Err(config_err("--max-sessions", "must be at least 1"));
    }
    if !(cli.session_idle.is_finite() && cli.session_idle > 0.0) {
        return Err(config_err(
            "--session-idle",
            "must be a positive number of seconds",
        ));
    }
    cfg.max_sessions = cli.max_sessions;
    cfg.session_idle = cli.session_idle;
    Ok(cfg)
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    let cfg = config(&cli)?;
    let key = cli.key_file.as_deref().map(shell::load::key).transpose()?;
    if let Some(p) = &cli.report_json {
        std::fs::write(p, b"{}")
            .map_err(|e| config_err(format!("--report-json {}", p.display()), e))?;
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
        tracing::info!(%local, path = cfg.path.name(), middleware = %cli.opts.middleware,
            gain_table = %cli.opts.gain_table, "controller started");
        let opts = controller::ServeOptions {
            key,
            realtime: cli.realtime,
            keep_warm: !cli.no_keep_warm,
        };
        controller::run_with(socket, cfg, opts, shutdown).await
    })?;
    tracing::info!(
        received = report.counters.received,
        replies = report.counters.replies,
        dropped = report.counters.drops.total(),
        handling_p99_us = report.handling.p99 * 1e6,
        "controller stopped"
    );
    if let Some(p) = &cli.report_json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}
