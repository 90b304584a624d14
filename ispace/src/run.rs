//! `ispace run`: orchestrate the three processes and report the result.

use crate::progress::Progress;
use crate::report::{ControllerPart, PlantPart, ProxyPart, RunReport};
use crate::spawn::{self, ChildConfigError, Proc};
use anyhow::{bail, Context};
use clap::Args;
use common::scenario::{Resolved, Scenario};
use shell::cli::ScenarioArgs;
use shell::exit::config_err;
use std::path::{Path as FsPath, PathBuf};
use std::time::Duration;

/// `ispace run` and `ispace sim`: the scenario, and where the results go.
#[derive(Args, Debug, Clone)]
pub struct RunOptions {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output folder (default out/<rtt>-<middleware> under the working folder, with -sim
    /// for `ispace sim`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the summary JSON here.
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
    /// `ispace run`: stream the plant's channels live to Foxglove while the run goes, a
    /// WebSocket server on this address (e.g. 127.0.0.1:8765; docs/RECORDING.md).
    #[arg(long)]
    pub live: Option<std::net::SocketAddr>,
    /// `ispace run`: an Origin (`scheme://host[:port]`) whose browser pages may open the
    /// live view, besides loopback ones and clients that send none; repeatable.
    #[arg(long = "live-origin", value_name = "ORIGIN", value_parser = recording::live_gate::parse_origin)]
    pub live_origin: Vec<String>,
    /// `ispace sim`: the outputs written into the output folder (`scenario.toml` always):
    /// `csv` trajectory.csv, `svg` trajectory.svg, `mcap` run.mcap, `summary` summary.json.
    /// `ispace run` writes them all.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Output::ALL)]
    pub outputs: Vec<Output>,
    /// `ispace sim`: record the ground truth's pose, twist and TF at every N-th sampling
    /// tick of run.mcap (1: every tick, one per row of trajectory.csv; the cost is at every
    /// tick whatever N). `ispace run` records every tick.
    #[arg(long, value_name = "N", default_value_t = recording::recorder::Layout::DEFAULT.ground_truth_every,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub ground_truth_every: u32,
    /// `ispace sim`: record `nav_msgs/Odometry` at every N-th sampling tick of run.mcap
    /// (0: none). `ispace run` records it at the default.
    #[arg(long, value_name = "N", default_value_t = recording::recorder::Layout::DEFAULT.odom_every)]
    pub odom_every: u32,
}

/// An output file of a run ([`RunOptions::outputs`]).
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    Csv,
    Svg,
    Mcap,
    Summary,
}

impl Output {
    /// Every output: the default.
    pub const ALL: [Output; 4] = [Output::Csv, Output::Svg, Output::Mcap, Output::Summary];
}

fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl RunOptions {
    /// Whether `o` is to be written.
    pub fn writes(&self, o: Output) -> bool {
        self.outputs.contains(&o)
    }

    /// The recording's layout of the ground truth.
    pub fn layout(&self) -> recording::recorder::Layout {
        recording::recorder::Layout {
            ground_truth_every: self.ground_truth_every,
            odom_every: self.odom_every,
        }
    }

    /// `--out`, or `out/<rtt>-<middleware>[-plus<extra>]<suffix>`.
    pub fn out_dir(&self, s: &Scenario, suffix: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            let mut name = format!(
                "{}-{}",
                sanitize(&s.network.rtt.to_string()),
                sanitize(s.controller.middleware.as_str())
            );
            if s.network.extra_delay != 0.0 {
                name.push_str(&format!("-plus{}", s.network.extra_delay));
            }
            name.push_str(suffix);
            PathBuf::from("out").join(name)
        })
    }

    /// Resolve the scenario, create the output folder and write `scenario.toml` into it,
    /// the path, robot and RTT-law files it names copied beside it (`crate::bundle`; the
    /// key file named by its absolute path, never copied), so the folder replays the run
    /// anywhere.
    pub fn prepare(&self, suffix: &str) -> anyhow::Result<(Resolved, PathBuf)> {
        let resolved = self.scenario.resolve()?;
        let out = self.out_dir(&resolved.scenario, suffix);
        std::fs::create_dir_all(&out)
            .map_err(|e| config_err(format!("--out {}", out.display()), e))?;
        let mut written = resolved.scenario.clone();
        crate::bundle::bundle(&mut written, &out, crate::bundle::KeyName::Absolute)?;
        shell::out::write(out.join(SCENARIO_FILE), written.to_toml())
            .with_context(|| format!("writing {}", out.join(SCENARIO_FILE).display()))?;
        Ok((resolved, out))
    }
}

/// The scenario file `ispace run` and `ispace sim` write into their output folder.
pub const SCENARIO_FILE: &str = "scenario.toml";

/// Make every file the scenario names absolute (a builtin path or robot stays a name).
pub fn absolute_files(s: &mut Scenario) {
    s.map_files(|f| {
        std::fs::canonicalize(f).map_or_else(|_| f.to_string(), |p| p.display().to_string())
    });
}

pub fn main(args: RunOptions) -> anyhow::Result<()> {
    if Output::ALL.iter().any(|o| !args.writes(*o)) {
        return Err(config_err(
            "--outputs",
            "ispace sim only (ispace run writes every output)",
        ));
    }
    if args.layout() != recording::recorder::Layout::DEFAULT {
        return Err(config_err(
            "--ground-truth-every/--odom-every",
            "ispace sim only (ispace run's plant records the default layout)",
        ));
    }
    // Validate everything and read every file before starting anything.
    let (resolved, out) = args.prepare("")?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let result = rt.block_on(orchestrate(&args, &resolved, &out));
    match result {
        Err(e) if e.downcast_ref::<ChildConfigError>().is_some() => {
            Err(config_err("configuration", e))
        }
        other => other,
    }
}

fn s(p: &FsPath) -> String {
    p.display().to_string()
}

async fn orchestrate(args: &RunOptions, resolved: &Resolved, out: &FsPath) -> anyhow::Result<()> {
    let scenario = &resolved.scenario;
    let scenario_file = s(&out.join(SCENARIO_FILE));
    let controller_json = out.join("controller.json");
    let proxy_json = out.join("proxy.json");
    let plant_json = out.join("plant.json");
    let csv = out.join("trajectory.csv");
    let delays_csv = out.join("proxy_delays.csv");
    let [plant_mcap, controller_mcap] = crate::record::PARTS.map(|p| out.join(p));
    let _ = std::fs::remove_file(&proxy_json);

    let mut controller = spawn::start(
        "controller",
        &with_scenario(
            &scenario_file,
            &[
                "--listen".into(),
                "127.0.0.1:0".into(),
                "--report-json".into(),
                s(&controller_json),
                "--mcap".into(),
                s(&controller_mcap),
            ],
        ),
    )?;
    let ctrl_addr = controller.listening().await?;

    let (mut proxy, target) = if scenario.network.is_impaired() {
        let files = (delays_csv.as_path(), proxy_json.as_path());
        let (p, a) = start_proxy(&scenario_file, ctrl_addr, files, &mut controller).await?;
        (Some(p), a)
    } else {
        (None, ctrl_addr)
    };

    let plant_io = plant_io(args, target, &csv, &plant_json, &plant_mcap);
    let mut plant = spawn::start("plant", &with_scenario(&scenario_file, &plant_io))?;
    let (plant_status, interrupted) = follow_plant(args, &mut plant).await?;
    if let Some(p) = proxy.as_mut() {
        p.terminate(Duration::from_secs(5)).await?;
    }
    controller.terminate(Duration::from_secs(5)).await?;
    // A plant that missed the goal exits INCOMPLETE with its summary written: it is
    // reported like any run. Any other failure lost the plant before its summary.
    if !plant_status.success() && plant_status.code() != Some(shell::exit::INCOMPLETE.into()) {
        bail!("lost the plant: it exited with {plant_status} before writing its summary");
    }

    let recording = crate::record::merge(out, &delays_csv)?;
    let report = RunReport {
        interrupted: Some(interrupted),
        recording: Some(recording),
        controller: match read_report(&controller_json) {
            Ok(r) => ControllerPart::Process(Box::new(r)),
            Err(_) => ControllerPart::Missing,
        },
        proxy: Some(match proxy.is_some().then(|| read_report(&proxy_json)) {
            Some(Ok(r)) => ProxyPart::Process(Box::new(r)),
            _ => ProxyPart::Missing,
        }),
        // The plant computed the same weights (`common::baseline`): their source, here.
        weights: common::baseline::weights(resolved).source.describe(),
        ..RunReport::new(
            "run",
            PlantPart::of_file(read_report(&plant_json)?),
            scenario.clone(),
            out,
        )
    };
    crate::report::finish(args, resolved, out, report, None)
}

/// The proxy in front of the controller at `upstream`, writing its delays and its report
/// to `files`, and its address; the controller stopped if the proxy does not come up.
async fn start_proxy(
    scenario_file: &str,
    upstream: std::net::SocketAddr,
    (delays_csv, proxy_json): (&FsPath, &FsPath),
    controller: &mut Proc,
) -> anyhow::Result<(Proc, std::net::SocketAddr)> {
    let io = [
        "--listen".into(),
        "127.0.0.1:0".into(),
        "--upstream".into(),
        upstream.to_string(),
        "--record".into(),
        s(delays_csv),
        "--report-json".into(),
        s(proxy_json),
    ];
    let mut p = spawn::start("netem-proxy", &with_scenario(scenario_file, &io))?;
    match p.listening().await {
        Ok(a) => Ok((p, a)),
        Err(e) => {
            let _ = controller.terminate(Duration::from_secs(2)).await;
            Err(e)
        }
    }
}

/// A child's arguments: every child reads the same scenario file; each gets only its own
/// I/O flags.
fn with_scenario(scenario_file: &str, io: &[String]) -> Vec<String> {
    let mut a = vec!["--scenario".to_string(), scenario_file.to_string()];
    a.extend(io.iter().cloned());
    a
}

/// The plant's I/O flags: its controller (or proxy) at `target`, its output files, the
/// live view.
fn plant_io(
    args: &RunOptions,
    target: std::net::SocketAddr,
    csv: &FsPath,
    plant_json: &FsPath,
    plant_mcap: &FsPath,
) -> Vec<String> {
    let mut io: Vec<String> = Vec::new();
    if let Some(a) = args.live {
        io.extend(["--live".into(), a.to_string()]);
        for o in &args.live_origin {
            io.extend(["--live-origin".into(), o.clone()]);
        }
    }
    io.extend([
        "--controller".into(),
        target.to_string(),
        "--bind".into(),
        "127.0.0.1:0".into(),
        "--csv".into(),
        s(csv),
        "--summary-json".into(),
        s(plant_json),
        "--progress".into(),
        "0.25".into(),
        "--mcap".into(),
        s(plant_mcap),
    ]);
    io
}

/// Show the plant's progress until it exits, passing the first shutdown signal on to it
/// (SIGINT); its exit status, and whether it was interrupted.
async fn follow_plant(
    args: &RunOptions,
    plant: &mut Proc,
) -> anyhow::Result<(std::process::ExitStatus, bool)> {
    let mut progress = Progress::new();
    let shutdown = shell::signal::shutdown();
    tokio::pin!(shutdown);
    let mut interrupted = false;
    loop {
        tokio::select! {
            line = plant.lines.next_line() => match line {
                Ok(Some(l)) => if !args.quiet { progress.handle_line(&l) },
                _ => break,
            },
            _ = &mut shutdown, if !interrupted => {
                interrupted = true;
                if let Some(pid) = plant.child.id() {
                    // SAFETY: kill(2) on our own child.
                    unsafe { libc::kill(pid as libc::pid_t, libc::SIGINT); }
                }
            }
        }
    }
    let plant_status = plant.child.wait().await?;
    if !args.quiet {
        progress.finish();
    }
    Ok((plant_status, interrupted))
}

/// A child's report file, typed.
fn read_report<T: serde::de::DeserializeOwned>(p: &FsPath) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
}
