//! What `ispace run` and `ispace sim` write and print at the end of a run: the typed
//! [`RunReport`] as `summary.json`, the trajectory figure and the result table.

use crate::run::RunOptions;
use anyhow::Context;
use common::controller_core::ControllerCounters;
use common::plant_core::PlantSummary;
use common::rtt::NetworkDrops;
use common::scenario::{Resolved, Scenario};
use controller::ControllerReport;
use netem_proxy::report::ProxyReport;
use plant::report::ProcessFigures;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path as FsPath;

/// `summary.json`: the plant's summary (its keys at the top level, as the plant writes
/// them), the scenario that was run, the controller's and the network's reports, and the
/// scenario's key settings repeated at the top level for scripts that read them there.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// `run` (three processes over UDP) or `sim` (virtual time).
    pub mode: &'static str,
    /// The plant's summary (`plant --summary-json`; in `sim`, the same core's).
    #[serde(flatten)]
    pub plant: PlantPart,
    pub scenario: Scenario,
    /// The controller's report (`controller --report-json`; in `sim`, the core's counters).
    pub controller: ControllerPart,
    /// The proxy's report (`run` only; null when no proxy ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub proxy: Option<ProxyPart>,
    /// The simulated network's drops and counts (`sim` with impairments only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkPart>,
    /// `run`: the user interrupted the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interrupted: Option<bool>,
    /// `sim`: wall time of the loop (s) and simulated seconds per wall second.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speedup: Option<f64>,
    /// `run.mcap`: messages per topic, in all, and the file's size (docs/RECORDING.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<Value>,
    pub extra_delay_s: f64,
    pub seed: u64,
    pub gain_table: String,
    pub split: String,
    /// Where J's weights `w1`, `w2` come from (`common::scenario::WeightsSource`).
    pub weights: &'static str,
    pub out_dir: String,
}

/// The plant's part of [`RunReport`]: its core's summary and, in `run`, what the plant
/// process measured (`plant --summary-json`, [`plant::report::SummaryFile`]).
#[derive(Debug, Clone, Serialize)]
pub struct PlantPart {
    #[serde(flatten)]
    pub summary: PlantSummary,
    #[serde(flatten)]
    pub process: Option<ProcessFigures>,
}

impl PlantPart {
    /// `sim`: the core's summary alone.
    pub fn of_core(summary: PlantSummary) -> Self {
        Self {
            summary,
            process: None,
        }
    }

    /// `run`: the plant process's `--summary-json` (its scenario gives way to the run's).
    pub fn of_file(file: plant::report::SummaryFile) -> Self {
        Self {
            summary: file.summary,
            process: Some(file.process),
        }
    }
}

/// A child process's report file: its report and the scenario it ran, as it understood
/// it (kept as the child wrote it: `ispace run`'s tests check the three agree).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ChildReport<T> {
    #[serde(flatten)]
    pub report: T,
    pub scenario: Value,
}

/// The controller's part of [`RunReport`].
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum ControllerPart {
    /// `sim`: the core's counters.
    Core(ControllerCounters),
    /// `run`: `controller --report-json`.
    Process(Box<ChildReport<ControllerReport>>),
    /// `run`: no report read back (null).
    Missing,
}

/// The proxy's part of [`RunReport`] (`run` only).
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum ProxyPart {
    /// `netem-proxy --report-json`.
    Process(Box<ChildReport<ProxyReport>>),
    /// No proxy ran, or no report read back (null).
    Missing,
}

/// The simulated network's part of [`RunReport`] (`sim`), keyed as netem-proxy's report
/// keys its directions.
#[derive(Debug, Clone, Serialize)]
pub struct NetworkPart {
    pub up: NetworkDir,
    pub down: NetworkDir,
}

/// One direction of [`NetworkPart`]: what it dropped, by reason, and what it duplicated,
/// corrupted and held back by FIFO order.
#[derive(Debug, Clone, Serialize)]
pub struct NetworkDir {
    pub dropped: NetworkDrops,
    pub duplicated: u64,
    pub corrupted: u64,
    pub fifo_held: u64,
}

impl RunReport {
    /// A report of `mode` around the plant's part `plant`.
    pub fn new(mode: &'static str, plant: PlantPart, scenario: Scenario, out: &FsPath) -> Self {
        Self {
            mode,
            plant,
            controller: ControllerPart::Missing,
            proxy: None,
            network: None,
            interrupted: None,
            wall_s: None,
            speedup: None,
            recording: None,
            extra_delay_s: scenario.network.extra_delay,
            seed: scenario.seed,
            gain_table: scenario.controller.gain_table.to_string(),
            split: scenario.network.split.to_string(),
            weights: "",
            out_dir: out.display().to_string(),
            scenario,
        }
    }
}

/// Write `summary.json` (and `--summary-json`) and `trajectory.svg` into `out` (those of
/// them [`RunOptions::outputs`] names), and print the result table. The plot is of `traj`
/// (x, y per row), or of `out/trajectory.csv` without it.
pub fn finish(
    args: &RunOptions,
    resolved: &Resolved,
    out: &FsPath,
    report: RunReport,
    traj: Option<Vec<[f64; 2]>>,
) -> anyhow::Result<()> {
    use crate::run::Output;
    let mut summary = serde_json::to_value(&report)?;
    let outcome = shell::outcome::of(&summary, shell::outcome::Limits::of(&resolved.scenario));
    outcome.insert_into(&mut summary);
    let text = serde_json::to_string_pretty(&summary)?;
    if args.writes(Output::Summary) {
        shell::out::write(out.join("summary.json"), &text)?;
    }
    if let Some(p) = &args.summary_json {
        shell::out::write(p, &text).with_context(|| format!("writing {}", p.display()))?;
    }
    if args.writes(Output::Svg) {
        let traj = traj.unwrap_or_else(|| {
            let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap_or_default();
            crate::svg::read_trajectory(&csv)
        });
        plot(resolved, &summary, outcome.completed, &traj, out)?;
    }
    crate::out::print(&result_text(&summary, &outcome, out)).context("writing to stdout")?;
    if outcome.missed() {
        return Err(shell::exit::Incomplete(outcome.detail).into());
    }
    Ok(())
}

/// `out/trajectory.svg`: the path and `traj`, titled with the run's figures.
fn plot(
    resolved: &Resolved,
    summary: &Value,
    completed: bool,
    traj: &[[f64; 2]],
    out: &FsPath,
) -> anyhow::Result<()> {
    let path = &resolved.path;
    let title = format!(
        "{} | rtt {} | {} | J1 {:.4}  J2 {:.2} s  J {:.2}{}",
        path.name(),
        summary["rtt_model"].as_str().unwrap_or(""),
        resolved.scenario.controller.middleware,
        summary["j1"].as_f64().unwrap_or(f64::NAN),
        summary["j2"].as_f64().unwrap_or(f64::NAN),
        summary["j"].as_f64().unwrap_or(f64::NAN),
        if completed { "" } else { " (goal NOT reached)" },
    );
    let robot = match summary["pose_source"].as_str() {
        Some("odometry") => "robot (odometry)",
        _ => "robot (ground truth)",
    };
    shell::out::write(
        out.join("trajectory.svg"),
        crate::svg::plot(path, traj, &title, robot),
    )?;
    Ok(())
}

/// What J means, printed under the figures (README, "Reading the result").
const J_MEANS: &str = "J = w1 J1 + w2 J2: lower is better";
const J_BASELINE: &str = "; 1 is the zero-delay loop (the weights are normalised on it)";
/// `ispace sim` of the builtin path, seed 1, per loop (`ispace/src/sim.rs`'s pinned figures).
const J_TYPICAL_PERIODIC: &str = "iSpace delay, builtin path, periodic loop: J about 0.82 with \
    gsm, 1.04 with gsm+, 9.4 without compensation (docs/RESULTS.md)";
const J_TYPICAL_STOP_AND_WAIT: &str = "iSpace delay, builtin path, stop-and-wait loop: J about \
    2.0 with gsm, 1.3 with gsm+, 26 without compensation (docs/RESULTS.md)";

/// The typical figures of the loop the run's scenario names.
fn j_typical(v: &Value) -> &'static str {
    match v["scenario"]["plant"]["loop"].as_str() {
        Some("stop-and-wait") => J_TYPICAL_STOP_AND_WAIT,
        _ => J_TYPICAL_PERIODIC,
    }
}

/// The result table printed at the end of a run.
fn result_text(v: &Value, outcome: &shell::outcome::Outcome, out: &FsPath) -> String {
    let mut t = String::new();
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let u = |k: &str| v[k].as_u64().unwrap_or(0);
    let st = |k: &str| v[k].as_str().unwrap_or("?").to_string();
    let _ = writeln!(
        t,
        "iSpace {}: path {} | rtt {} | middleware {}",
        st("mode"),
        st("path"),
        st("rtt_model"),
        st("middleware")
    );
    if outcome.completed {
        let _ = writeln!(t, "  result         {}", outcome.detail);
    } else {
        let _ = writeln!(
            t,
            "  result         goal NOT reached ({}): {}",
            outcome.reason.as_str(),
            outcome.detail
        );
    }
    // A run cut short has a J of the part it ran: not comparable with a complete run's.
    let cut = if outcome.completed {
        String::new()
    } else {
        format!(
            "  NOT REACHED: of the first {:.2} s only, not comparable",
            f("j2")
        )
    };
    let _ = writeln!(t, "  J1             {:.4} m s", f("j1"));
    let _ = writeln!(t, "  J2             {:.3} s", f("j2"));
    let _ = writeln!(
        t,
        "  J              {:.3}{cut}  (w1 {}, w2 {}: {})",
        f("j"),
        f("w1"),
        f("w2"),
        st("weights")
    );
    // 1 is the zero-delay loop only for weights normalised on it (not for --weights).
    let baseline = if st("weights") == common::scenario::WeightsSource::Set.describe() {
        ""
    } else {
        J_BASELINE
    };
    let _ = writeln!(t, "                 {J_MEANS}{baseline}");
    let _ = writeln!(t, "                 {}", j_typical(v));
    let _ = writeln!(
        t,
        "  RTT (plant)    mean {:.1} ms  p50 {:.1}  p99 {:.1}  min {:.1}  max {:.1}  (n {})",
        f("rtt_mean_s") * 1e3,
        f("rtt_p50_s") * 1e3,
        f("rtt_p99_s") * 1e3,
        f("rtt_min_s") * 1e3,
        f("rtt_max_s") * 1e3,
        u("rtt_count")
    );
    let _ = writeln!(
        t,
        "  packets        samples {}  commands applied {}  resends {}  dropped malformed {}  stale {}",
        u("samples"),
        u("commands_applied"),
        u("resends"),
        u("dropped_malformed"),
        u("dropped_stale")
    );
    let _ = writeln!(t, "  output         {}", out.display());
    t
}
