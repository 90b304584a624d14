//! The command line. `netem-proxy --listen HOST:PORT --upstream HOST:PORT [...]` runs the
//! proxy; `netem-proxy export-netem-table` writes an iproute2 netem distribution table and
//! prints the matching `tc` command; `netem-proxy export-hist` writes a histogram CSV
//! (this regenerates `data/ispace_rtt_hist.csv`).
//!
//! Process contract: after binding, exactly one line `listening on ADDR` goes to stdout
//! (flushed); logs (`RUST_LOG`, default `info`) and a one-line summary go to stderr.
//! A bad flag, spec, file or address prints ONE line on stderr and exits with code 2.
//! Ctrl-C or SIGTERM stop the proxy cleanly (report written, exit 0).

use std::io::Write;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use common::rtt::{netem_dist, netem_dist_from_samples, parse_seconds, RttModel, RttSpec};

use crate::config::{read_rtt_file, ProxyConfig, ProxyError};

/// UDP proxy that delays plant <-> controller datagrams by a seeded RTT model.
#[derive(Debug, Parser)]
#[command(
    name = "netem-proxy",
    version,
    about,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: ServeArgs,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write an iproute2 netem distribution table (NAME.dist) and print the tc command.
    ExportNetemTable(ExportNetemArgs),
    /// Write the histogram of a builtin:/hist: RTT spec as CSV (lo_s,hi_s,weight).
    ExportHist(ExportHistArgs),
}

/// The RTT model flags shared by the proxy and the exporters.
#[derive(Debug, Args, Clone)]
pub struct RttArgs {
    /// RTT model: none | builtin:ispace | builtin:regimes | hist:FILE | trace:FILE | ping:FILE |
    /// const:SECONDS (docs/PROXY.md, "RTT models").
    #[arg(long, default_value = "builtin:ispace")]
    pub rtt: String,
    /// Constant added to every RTT, seconds (e.g. 0.35 or 350ms).
    #[arg(long, default_value = "0", allow_hyphen_values = true)]
    pub extra_delay: String,
}

/// Flags of the proxy itself (its I/O), and the scenario (the network it applies).
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address the plant sends to (port 0 picks a free port; see the `listening on` line).
    #[arg(long, required = true)]
    pub listen: Option<String>,
    /// Address of the controller.
    #[arg(long, required = true)]
    pub upstream: Option<String>,
    /// Write a CSV of applied delays (t_s,dir,flow,delay_s,rtt_s).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Write the JSON report here at shutdown.
    #[arg(long)]
    pub report_json: Option<PathBuf>,
    /// Maximum concurrent flows (client addresses).
    #[arg(long, default_value_t = 1024)]
    pub max_flows: usize,
    /// Maximum concurrent flows of one source IP address (an IPv6 /64).
    #[arg(long, default_value_t = 64)]
    pub max_flows_per_source: usize,
    /// Most datagrams a second from one source IP address (an IPv6 /64); more are
    /// dropped (source_rate). Not the scenario's `--source-rate`, which is the
    /// controller's.
    #[arg(long, default_value_t = 10_000.0)]
    pub max_rate_per_source: f64,
    /// Larger datagrams are dropped (bytes, at most 65507).
    #[arg(long, default_value_t = 2048)]
    pub max_datagram: usize,
    /// Evict a flow after this many seconds without traffic.
    #[arg(long, default_value = "60", allow_hyphen_values = true)]
    pub idle_timeout: String,
    /// The datapath thread sleeps until this many microseconds before each release,
    /// then spins (polling its sockets) to the exact instant.
    #[arg(long, default_value_t = 100)]
    pub spin_us: u64,
    /// After releasing a datagram upstream, keep polling (spinning) for up to this many
    /// microseconds for the reply instead of sleeping, so the reply leaves without the
    /// datapath thread's wake-up (0: off).
    #[arg(long, default_value_t = 50)]
    pub linger_us: u64,
    /// Before a release onto a path idle for over 1 ms, wake this many microseconds earlier
    /// than --spin-us and send one byte through loopback to a private socket, to pull the
    /// kernel's UDP path back into the caches (0: off; see docs/PROXY.md).
    #[arg(long, default_value_t = 200)]
    pub warm_up_us: u64,
    /// Do not ask for SCHED_FIFO priority for the datapath thread.
    #[arg(long)]
    pub no_realtime: bool,
    /// Do not ask the kernel to keep CPUs out of deep idle states while running
    /// (`/dev/cpu_dma_latency` at 0 µs; see docs/PERFORMANCE.md).
    #[arg(long)]
    pub no_pm_qos: bool,
    #[command(flatten)]
    pub scenario: shell::cli::ScenarioArgs,
}

/// Flags of `export-netem-table`.
#[derive(Debug, Args)]
pub struct ExportNetemArgs {
    #[command(flatten)]
    pub rtt: RttArgs,
    /// Output file (NAME.dist); stdout when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Distribution name for tc (default: the --out file stem, else "ispace").
    #[arg(long)]
    pub name: Option<String>,
    /// Network device in the printed tc command.
    #[arg(long, default_value = "eth0")]
    pub dev: String,
}

/// Flags of `export-hist`.
#[derive(Debug, Args)]
pub struct ExportHistArgs {
    /// builtin:ispace or hist:FILE.
    #[arg(long, default_value = "builtin:ispace")]
    pub rtt: String,
    /// Output file; stdout when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn cfg_err<E: std::fmt::Display>(e: E) -> ProxyError {
    ProxyError::Config(e.to_string())
}

/// Resolve `HOST:PORT` to its first socket address.
pub fn resolve(flag: &str, s: &str) -> Result<SocketAddr, ProxyError> {
    s.to_socket_addrs()
        .map_err(|e| ProxyError::Config(format!("invalid --{flag} '{s}': {e}")))?
        .next()
        .ok_or_else(|| ProxyError::Config(format!("invalid --{flag} '{s}': no address")))
}

/// Parse and read everything the RTT flags name: the spec, its file text, the extra delay.
fn rtt_inputs(a: &RttArgs) -> Result<(RttSpec, Option<String>, f64), ProxyError> {
    let spec = RttSpec::parse(&a.rtt).map_err(cfg_err)?;
    let extra = parse_seconds(&a.extra_delay)
        .map_err(|e| ProxyError::Config(format!("--extra-delay: {e}")))?;
    let text = read_rtt_file(&spec)?;
    Ok((spec, text, extra))
}

impl ServeArgs {
    /// Turn the flags into `(listen address, config, report path)`.
    pub fn to_config(&self) -> Result<(SocketAddr, ProxyConfig, Option<PathBuf>), ProxyError> {
        let listen = resolve("listen", self.listen.as_deref().unwrap_or_default())?;
        let upstream = resolve("upstream", self.upstream.as_deref().unwrap_or_default())?;
        // The proxy needs the network alone: the path, robot and key files the scenario
        // names may live only on the plant's and the controller's hosts.
        let s = self
            .scenario
            .scenario()
            .map_err(|e| ProxyError::Config(format!("{e:#}")))?;
        let net = shell::load::network(&s).map_err(|e| ProxyError::Config(format!("{e:#}")))?;
        // The proxy holds the law: it warns about one that will make the run miss its goal.
        shell::sanity::warn(&s.plant, &net);
        let idle = parse_seconds(&self.idle_timeout)
            .map_err(|e| ProxyError::Config(format!("--idle-timeout: {e}")))?;
        let cfg = ProxyConfig {
            upstream,
            network: net,
            record: self.record.clone(),
            max_flows: self.max_flows,
            max_flows_per_source: self.max_flows_per_source,
            source_rate: self.max_rate_per_source,
            max_datagram: self.max_datagram,
            idle_timeout: Duration::from_secs_f64(idle),
            spin_margin: Duration::from_micros(self.spin_us),
            linger: Duration::from_micros(self.linger_us),
            warm_lead: Duration::from_micros(self.warm_up_us),
            realtime: !self.no_realtime,
        };
        cfg.validate()?;
        Ok((listen, cfg, self.report_json.clone()))
    }
}

fn write_out(out: Option<&Path>, text: &str) -> Result<(), ProxyError> {
    match out {
        Some(p) => shell::out::write(p, text)
            .map_err(|e| ProxyError::Config(format!("cannot write '{}': {e}", p.display()))),
        None => std::io::stdout()
            .write_all(text.as_bytes())
            .map_err(|e| ProxyError::Io(format!("stdout: {e}"))),
    }
}

/// `export-netem-table`: returns the lines to print (tc command and install hint).
pub fn export_netem(a: &ExportNetemArgs) -> Result<Vec<String>, ProxyError> {
    let (spec, text, extra) = rtt_inputs(&a.rtt)?;
    let model = RttModel::new(&spec, text.as_deref(), 0, 0.0).map_err(cfg_err)?;
    let dist = if let Some(h) = model.histogram() {
        netem_dist(h)
    } else if let Some(t) = model.trace() {
        netem_dist_from_samples(t.values())
    } else {
        return Err(ProxyError::Config(format!(
            "--rtt {spec} has no spread: use 'tc qdisc ... netem delay VALUE' without a distribution"
        )));
    }
    .map_err(cfg_err)?;
    let name = a
        .name
        .clone()
        .or_else(|| {
            a.out
                .as_ref()
                .and_then(|p| p.file_stem())
                .map(|s| s.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "ispace".into());
    write_out(a.out.as_deref(), &dist.to_text(&name))?;
    let mut lines = vec![
        format!(
            "# copy the table to tc's library: cp {} /usr/lib/tc/{name}.dist  (or set TC_LIB_DIR)",
            a.out
                .as_ref()
                .map_or_else(|| format!("{name}.dist"), |p| p.display().to_string())
        ),
        dist.tc_command(&a.dev, &name, extra),
    ];
    if dist.clamped > 0 {
        lines.push(format!(
            "# warning: {} table entries were clamped (law beyond +-4 sigma)",
            dist.clamped
        ));
    }
    Ok(lines)
}

/// `export-hist`.
pub fn export_hist(a: &ExportHistArgs) -> Result<(), ProxyError> {
    let spec = RttSpec::parse(&a.rtt).map_err(cfg_err)?;
    let text = read_rtt_file(&spec)?;
    let model = RttModel::new(&spec, text.as_deref(), 0, 0.0).map_err(cfg_err)?;
    let h = model
        .histogram()
        .ok_or_else(|| ProxyError::Config(format!("--rtt {spec} is not a histogram")))?;
    write_out(a.out.as_deref(), &h.to_csv())
}

/// Print the one-line error and map it to the exit code.
fn fail(e: &ProxyError) -> ExitCode {
    let _ = writeln!(std::io::stderr(), "netem-proxy: error: {e}");
    ExitCode::from(e.exit_code())
}

/// The binary's entry point.
pub fn main_entry() -> ExitCode {
    let cli = match shell::exit::parse_cli::<Cli>("netem-proxy") {
        Ok(c) => c,
        Err(code) => return code,
    };
    match &cli.command {
        Some(Command::ExportNetemTable(a)) => match export_netem(a) {
            Ok(lines) => {
                for l in lines {
                    if a.out.is_some() {
                        println!("{l}");
                    } else {
                        let _ = writeln!(std::io::stderr(), "{l}");
                    }
                }
                ExitCode::SUCCESS
            }
            Err(e) => fail(&e),
        },
        Some(Command::ExportHist(a)) => match export_hist(a) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(&e),
        },
        None => match serve(&cli.run) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(&e),
        },
    }
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn serve(args: &ServeArgs) -> Result<(), ProxyError> {
    // Before the configuration is read: its warnings (`shell::sanity`) are logged.
    init_tracing();
    let (listen, cfg, report_path) = args.to_config()?;
    let prepared = crate::prepare(cfg)?;
    let _pm_qos = shell::pm_qos::hold_unless(args.no_pm_qos, "netem-proxy");
    // Create the report file now so an unwritable path fails before we start.
    let report_file = report_path
        .as_ref()
        .map(|p| {
            shell::out::create(p).map_err(|e| {
                ProxyError::Config(format!("cannot create report file '{}': {e}", p.display()))
            })
        })
        .transpose()?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| ProxyError::Io(format!("tokio runtime: {e}")))?;
    let report = rt.block_on(async move {
        // Install the signal handlers before announcing the port.
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .map_err(|e| ProxyError::Io(format!("SIGTERM handler: {e}")))?;
        let socket = tokio::net::UdpSocket::bind(listen)
            .await
            .map_err(|e| ProxyError::Config(format!("cannot bind --listen {listen}: {e}")))?;
        let local = socket
            .local_addr()
            .map_err(|e| ProxyError::Io(format!("listening socket: {e}")))?;
        {
            let mut out = std::io::stdout().lock();
            writeln!(out, "listening on {local}")
                .and_then(|_| out.flush())
                .map_err(|e| ProxyError::Io(format!("stdout: {e}")))?;
        }
        tracing::info!(
            "proxy {local} -> {} with rtt {}",
            args.upstream.as_deref().unwrap_or(""),
            prepared.label()
        );
        let shutdown = async move {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
        };
        crate::run_prepared(socket, prepared, shutdown).await
    })?;
    if let (Some(mut f), Some(p)) = (report_file, report_path.as_ref()) {
        // The report, and the scenario this proxy ran, as it understood it.
        let scenario = args
            .scenario
            .scenario()
            .map_err(|e| ProxyError::Config(format!("{e:#}")))?;
        let mut v =
            serde_json::to_value(&report).map_err(|e| ProxyError::Io(format!("report: {e}")))?;
        if let serde_json::Value::Object(m) = &mut v {
            m.insert(
                "scenario".into(),
                serde_json::to_value(&scenario)
                    .map_err(|e| ProxyError::Io(format!("report: {e}")))?,
            );
        }
        let json =
            serde_json::to_string_pretty(&v).map_err(|e| ProxyError::Io(format!("report: {e}")))?;
        f.write_all(json.as_bytes())
            .and_then(|_| f.write_all(b"\n"))
            .map_err(|e| {
                ProxyError::Io(format!("cannot write report file '{}': {e}", p.display()))
            })?;
    }
    let _ = writeln!(std::io::stderr(), "{}", report.summary_line());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::rtt::SplitPolicy;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("netem-proxy").chain(args.iter().copied()))
    }

    #[test]
    fn no_two_flags_clash() {
        shell::cli::assert_no_flag_clashes::<Cli>();
    }

    #[test]
    fn run_flags_become_a_config() {
        let cli = parse(&[
            "--listen",
            "127.0.0.1:0",
            "--upstream",
            "127.0.0.1:5000",
            "--rtt",
            "const:236.9ms",
            "--extra-delay",
            "0.35",
            "--split",
            "fraction:0.5",
            "--seed",
            "9",
            "--max-flows",
            "3",
        ])
        .unwrap();
        assert!(cli.command.is_none());
        let (listen, cfg, report) = cli.run.to_config().unwrap();
        assert_eq!(listen.port(), 0);
        assert_eq!(cfg.upstream.port(), 5000);
        let net = &cfg.network;
        assert_eq!(net.rtt, RttSpec::Const(0.2369));
        assert_eq!(net.extra_delay, 0.35);
        assert_eq!(net.split, SplitPolicy::Fraction(0.5));
        assert_eq!((net.seed, cfg.max_flows, net.queue), (9, 3, 4096));
        assert!(report.is_none());
    }

    #[test]
    fn defaults_and_errors() {
        let cli = parse(&["--listen", "127.0.0.1:0", "--upstream", "127.0.0.1:1"]).unwrap();
        let (_, cfg, _) = cli.run.to_config().unwrap();
        assert_eq!(cfg.network.rtt, RttSpec::BuiltinIspace);
        assert_eq!(cfg.network.split, SplitPolicy::Uplink);
        assert!(parse(&["--listen", "127.0.0.1:0"]).is_err());
        // Each bad value with the stage that must reject it (the parser, for a value of
        // the wrong form; the validation otherwise) and that stage's own message.
        for (bad, by_parser, message) in [
            (
                vec!["--rtt", "hist:/nonexistent"],
                false,
                "--rtt hist:/nonexistent: cannot read /nonexistent",
            ),
            (
                vec!["--rtt", "gamma:1"],
                true,
                "invalid rtt spec 'gamma:1': unknown kind",
            ),
            (
                vec!["--split", "sideways"],
                true,
                "invalid split policy 'sideways'",
            ),
            (
                vec!["--extra-delay", "-1"],
                true,
                "invalid duration '-1': negative",
            ),
            (
                vec!["--max-datagram", "99999"],
                false,
                "--max-datagram must be in 1..=65507 (got 99999)",
            ),
        ] {
            let mut a = vec!["--listen", "127.0.0.1:0", "--upstream", "127.0.0.1:1"];
            a.extend(bad.iter());
            let e = match parse(&a) {
                Err(e) => {
                    assert!(by_parser, "{bad:?}: rejected by the parser: {e}");
                    e.to_string()
                }
                Ok(cli) => {
                    assert!(!by_parser, "{bad:?}: the parser accepted it");
                    let e = cli.run.to_config().unwrap_err();
                    assert_eq!(e.exit_code(), 2, "{bad:?}");
                    assert!(!e.to_string().contains('\n'));
                    e.to_string()
                }
            };
            assert!(e.contains(message), "{bad:?}: '{e}' lacks '{message}'");
        }
        let e = parse(&["--listen", "nowhere", "--upstream", "127.0.0.1:1"])
            .unwrap()
            .run
            .to_config()
            .unwrap_err();
        assert!(e.to_string().starts_with("invalid --listen 'nowhere'"));
    }

    #[test]
    fn export_subcommand_parses_and_writes() {
        let cli = parse(&[
            "export-netem-table",
            "--rtt",
            "builtin:ispace",
            "--dev",
            "lo",
            "--name",
            "ispace",
        ])
        .unwrap();
        let Some(Command::ExportNetemTable(a)) = cli.command else {
            panic!("subcommand")
        };
        let p = std::env::temp_dir().join(format!("netem-proxy-test-{}.dist", std::process::id()));
        let a = ExportNetemArgs {
            out: Some(p.clone()),
            ..a
        };
        let lines = export_netem(&a).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!(
            common::rtt::netem::parse_dist_text(&text).unwrap().len(),
            4096
        );
        assert_eq!(
            lines[1],
            "tc qdisc add dev lo root netem delay 236900us 12700us distribution ispace"
        );
        let none = ExportNetemArgs {
            rtt: RttArgs {
                rtt: "const:0.2".into(),
                extra_delay: "0".into(),
            },
            out: None,
            name: None,
            dev: "lo".into(),
        };
        assert!(export_netem(&none)
            .unwrap_err()
            .to_string()
            .contains("no spread"));
    }
}
