//! `ispace lab arena`: every delay compensator (`common::middleware`) on every scenario of
//! [`SCENARIOS`] in each loop of `--loops` (stop-and-wait, periodic), `--runs` seeded
//! virtual-time runs per cell on all cores, plus `--real-runs` runs over real UDP (`ispace
//! run`, the three binaries on loopback) on the iSpace and +0.35 s scenarios. Per cell: the
//! mean J with its 95 % confidence interval, the compensator's own zero-delay J in that
//! loop, and the difference to the best of its scenario and loop paired by seed (a tie
//! when its interval holds 0). Writes `arena.md` (the table), `arena.json` (also on stdout
//! with `--json`), `arena.csv` (one line per run) and `arena.svg` (box plots of J).
//! docs/ARENA.md explains the metrics and shows how to add a compensator.

use super::{pool, resolve, write, write_scenario, Common};
use common::analysis::arena::{
    deviation, fixed as f, interval as ci, pair_with_best, verdict, versus_best, Cell, RunResult,
};
use common::plant_core::LoopMode;
use common::rtt::{Gilbert, RttSpec};
use common::scenario::{MiddlewareKind, Scenario};
use common::stats::quantile_sorted;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path as FsPath;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[command(flatten)]
    pub common: Common,
    /// Seeded virtual-time runs per cell (seeds --seed, --seed + 1, ...).
    #[arg(long, default_value_t = 1000)]
    pub runs: u64,
    /// Real-UDP runs per cell on the iSpace and +0.35 s scenarios (`ispace run`).
    #[arg(long, default_value_t = 0)]
    pub real_runs: u64,
    /// Real-UDP runs at once. Each run's processes mostly sleep (a few % of a core); more at
    /// once adds host scheduling jitter to every run.
    #[arg(long, default_value_t = 2)]
    pub real_jobs: usize,
    /// Quantile of each scenario's RTT law the playout buffer holds commands to.
    #[arg(long, default_value_t = 0.99)]
    pub playout_quantile: f64,
    /// Print the JSON result on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Only these compensators, comma-separated (default: every one of the arena's).
    #[arg(long, value_delimiter = ',', value_parser = compensator)]
    pub compensators: Vec<MiddlewareKind>,
    /// Only these scenarios, comma-separated: ispace, ispace+0.35s, 600ms, ispace+ge1%,
    /// heavy-tail, regimes, or a name given by --law (default: all).
    #[arg(long, value_delimiter = ',')]
    pub scenarios: Vec<String>,
    /// A law of your own as one more scenario, NAME=SPEC with SPEC any `--rtt` value, e.g.
    /// `--law wifi=ping:wifi.log` (a `ping -D` log) or `--law lab=trace:rtt.txt`. Repeatable.
    #[arg(long = "law", value_name = "NAME=SPEC", value_parser = user_law)]
    pub laws: Vec<(String, String)>,
    /// The loops, comma-separated: stop-and-wait (one command per round trip), periodic
    /// (a sample every period, every sample answered).
    #[arg(long, value_delimiter = ',', value_parser = loop_name, default_value = "stop-and-wait,periodic")]
    pub loops: Vec<LoopMode>,
    /// Seeded runs per candidate of the speed-scaling tolerance sweep, per scenario and
    /// loop (seeds apart from the arena's own).
    #[arg(long, default_value_t = 3)]
    pub tune_runs: u64,
}

fn loop_name(s: &str) -> Result<LoopMode, String> {
    s.parse()
}

/// The flags that narrow or widen the arena, as given, for the title's command line (so
/// that a subset's table names the command that reproduces it).
fn subset_flags(args: &Args) -> String {
    let join = |v: Vec<String>| v.join(",");
    let mut f = String::new();
    if args.loops != [LoopMode::StopAndWait, LoopMode::Periodic] {
        f += &format!(
            " --loops {}",
            join(args.loops.iter().map(|l| l.to_string()).collect())
        );
    }
    if !args.compensators.is_empty() {
        let names = args.compensators.iter().map(|c| c.to_string()).collect();
        f += &format!(" --compensators {}", join(names));
    }
    if !args.scenarios.is_empty() {
        f += &format!(" --scenarios {}", join(args.scenarios.clone()));
    }
    for (name, spec) in &args.laws {
        f += &format!(" --law {name}={spec}");
    }
    f
}

/// The speed-scaling tolerances (m per delay) the arena tries per scenario and loop.
pub const SPEED_TOLERANCES: [f64; 6] = [0.01, 0.015, 0.02, 0.03, 0.045, 0.07];

/// Where the tuning seeds start (far from the arena's seeds).
pub const TUNE_SEED_BASE: u64 = 1_000_000;

fn compensator(s: &str) -> Result<MiddlewareKind, String> {
    s.parse()
        .map_err(|e: common::middleware::registry::UnknownMiddleware| e.to_string())
}

/// `--law NAME=SPEC`: a name of letters, digits, `-`, `_`, `.`, `+` or `%`, and an
/// `--rtt` spec.
fn user_law(s: &str) -> Result<(String, String), String> {
    let (name, spec) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=SPEC, e.g. wifi=ping:wifi.log (got `{s}`)"))?;
    let ok = |c: char| c.is_ascii_alphanumeric() || "-_.+%".contains(c);
    if name.is_empty() || !name.chars().all(ok) {
        return Err(format!(
            "law name `{name}`: use letters, digits, -, _, ., + or %"
        ));
    }
    common::rtt::RttSpec::parse(spec).map_err(|e| e.to_string())?;
    Ok((name.to_string(), spec.to_string()))
}

/// What a scenario of the arena changes in the default scenario: its delay law.
#[derive(Debug, Clone)]
pub enum Law {
    /// The default law (the iSpace RTT histogram).
    Default,
    /// The default law plus a constant (s), as `--extra-delay`.
    Extra(f64),
    /// Another RTT law, as `--rtt`.
    Rtt(RttSpec),
    /// The default law with Gilbert-Elliott loss both ways, as `--gilbert`.
    Gilbert(Gilbert),
}

impl Law {
    fn apply(&self, s: &mut Scenario) {
        let n = &mut s.network;
        match self {
            Law::Default => {}
            Law::Extra(d) => n.extra_delay = *d,
            Law::Rtt(r) => n.rtt = r.clone(),
            Law::Gilbert(g) => {
                n.up.gilbert = Some(*g);
                n.down.gilbert = Some(*g);
            }
        }
    }
}

/// A scenario of the arena: its name, its law, whether it has real runs.
#[derive(Debug, Clone)]
pub struct ArenaScenario {
    pub name: String,
    pub law: Law,
    pub real: bool,
}

/// How [`SCENARIOS`] writes a law: `extra:S`, `gilbert:P,R` or an `--rtt` spec (empty:
/// the default).
fn law(spec: &str) -> anyhow::Result<Law> {
    Ok(if spec.is_empty() {
        Law::Default
    } else if let Some(d) = spec.strip_prefix("extra:") {
        Law::Extra(common::rtt::parse_seconds(d)?)
    } else if let Some(g) = spec.strip_prefix("gilbert:") {
        Law::Gilbert(Gilbert::parse(g)?)
    } else {
        Law::Rtt(RttSpec::parse(spec)?)
    })
}

/// The arena's own delay scenarios (docs/ARENA.md): name, law ([`law`]'s form), real
/// runs. A `hist:NAME` law is one of [`LAWS`], written into `OUT/laws/` by the run.
pub const SCENARIOS: &[(&str, &str, bool)] = &[
    ("ispace", "", true),
    ("ispace+0.35s", "extra:0.35", true),
    ("600ms", "hist:rtt_600ms_hist.csv", false),
    ("ispace+ge1%", "gilbert:0.00505,0.5", false),
    ("heavy-tail", "hist:rtt_heavy_hist.csv", false),
    ("regimes", "builtin:regimes", false),
];

/// The scenarios of a run: the arena's own ([`SCENARIOS`], their laws in `laws`) and the
/// user's (`--law`), only those named by `only` when it is not empty.
pub fn scenarios(
    laws: &FsPath,
    user: &[(String, String)],
    only: &[String],
) -> anyhow::Result<Vec<ArenaScenario>> {
    let own = SCENARIOS.iter().map(|&(name, spec, real)| {
        let spec = match spec.strip_prefix("hist:") {
            Some(f) => format!("hist:{}", laws.join(f).display()),
            None => spec.to_string(),
        };
        Ok(ArenaScenario {
            name: name.into(),
            law: law(&spec)?,
            real,
        })
    });
    let theirs = user.iter().map(|(name, spec)| {
        Ok(ArenaScenario {
            name: name.clone(),
            law: Law::Rtt(RttSpec::parse(spec)?),
            real: false,
        })
    });
    let all: Vec<ArenaScenario> = own.chain(theirs).collect::<anyhow::Result<_>>()?;
    for (i, sc) in all.iter().enumerate() {
        if all[..i].iter().any(|o| o.name == sc.name) {
            return Err(shell::exit::config_err(
                format!("--law {}", sc.name),
                "the arena already has a scenario of that name",
            ));
        }
    }
    for n in only {
        if !all.iter().any(|sc| &sc.name == n) {
            let names: Vec<&str> = all.iter().map(|c| c.name.as_str()).collect();
            return Err(shell::exit::config_err(
                "--scenarios",
                format!("unknown arena scenario `{n}` (known: {})", names.join(", ")),
            ));
        }
    }
    Ok(all
        .into_iter()
        .filter(|sc| only.is_empty() || only.contains(&sc.name))
        .collect())
}

/// The laws of the arena's own scenarios: file name and text (`data/`).
pub const LAWS: &[(&str, &str)] = &[
    (
        "rtt_600ms_hist.csv",
        include_str!("../../../data/rtt_600ms_hist.csv"),
    ),
    (
        "rtt_heavy_hist.csv",
        include_str!("../../../data/rtt_heavy_hist.csv"),
    ),
];

/// The compensators in the arena: the registry's marked for it (`hold` is a reference
/// row, `gs` and `fp` are halves of the GSM: `lab compare` has them).
pub fn compensators() -> Vec<MiddlewareKind> {
    MiddlewareKind::all()
        .filter(|k| k.descriptor().arena)
        .collect()
}

/// Speed above which the robot counts as moving (m/s).
const MOVING_M_S: f64 = 0.005;

/// What [`sim_run`] watches: the distance rows and how long the robot moved unattended.
#[derive(Default)]
struct Watch {
    rows: Vec<(f64, f64)>,
    last_command: f64,
    unattended: f64,
}

impl common::sim::LoopObserver for Watch {
    fn row(&mut self, _: &common::plant_core::PlantCore, row: &common::plant_core::TrajectoryRow) {
        self.rows.push((row.t, row.dist));
        if row.vel.v.abs() > MOVING_M_S {
            self.unattended = self.unattended.max(row.t - self.last_command);
        }
    }
    fn applied(&mut self, now: f64, _: &common::plant_core::PlantCore, _: &[u8]) {
        self.last_command = now;
    }
}

fn sim_run(s: Scenario) -> anyhow::Result<RunResult> {
    let r = resolve(validated(s)?)?;
    let mut w = Watch::default();
    let o = crate::sim::simulate_observed(&r, &common::baseline::weights(&r), &mut w)?;
    let s = &o.summary;
    let (rms, worst) = deviation(&w.rows, s.j2);
    let pred = (o.prediction_error.count > 0).then_some(o.prediction_error.p50);
    Ok(RunResult {
        reached: s.reached_goal,
        j: s.j,
        j1: s.j1,
        j2: s.j2,
        rms,
        worst,
        pred,
        unattended: w.unattended,
        watchdog_stops: s.watchdog_stops,
    })
}

/// One `ispace run` of `s` over real UDP, in `dir`.
fn real_run(dir: &FsPath, name: &str, s: Scenario) -> anyhow::Result<RunResult> {
    let file = write_scenario(dir, name, &validated(s)?)?;
    let out = dir.join("real").join(name);
    let exe = std::env::current_exe()?;
    let status = std::process::Command::new(exe)
        .args(["run", "--quiet", "--scenario"])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .status()?;
    // A run that missed the goal (exit INCOMPLETE) is counted as incomplete, as in `sim`.
    anyhow::ensure!(
        status.success() || status.code() == Some(shell::exit::INCOMPLETE.into()),
        "ispace run {name}: {status}"
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let csv = std::fs::read_to_string(out.join("trajectory.csv"))?;
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |k: &str| head.iter().position(|h| *h == k);
    let (ti, di) = (col("t"), col("dist"));
    let rows: Vec<(f64, f64)> = lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.get(ti?)?.parse().ok()?, f.get(di?)?.parse().ok()?))
        })
        .collect();
    let num = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let (rms, worst) = deviation(&rows, num("j2"));
    let p = &v["controller"]["prediction_error"];
    let pred =
        (p["count"].as_u64().unwrap_or(0) > 0).then(|| p["p50"].as_f64().unwrap_or(f64::NAN));
    Ok(RunResult {
        reached: v["reached_goal"].as_bool().unwrap_or(false),
        j: num("j"),
        j1: num("j1"),
        j2: num("j2"),
        rms,
        worst,
        pred,
        unattended: f64::NAN,
        watchdog_stops: v["watchdog_stops"].as_u64().unwrap_or(0),
    })
}

/// The `q` quantile of a scenario's RTT law (200 000 seeded draws, extra delay included;
/// a time-indexed law sampled every 10 ms, its losses skipped).
fn law_quantile(sc: &ArenaScenario, q: f64) -> anyhow::Result<f64> {
    let mut s = Scenario::default();
    sc.law.apply(&mut s);
    let r = resolve(validated(s)?)?;
    let mut m = r.network_config().rtt_model()?;
    let mut v: Vec<f64> = (0..200_000).map(|_| m.next_rtt()).collect();
    v.sort_by(f64::total_cmp);
    Ok((quantile_sorted(&v, q) * 1e3).ceil() / 1e3)
}

/// `s`, validated as a scenario file or flags are.
fn validated(s: Scenario) -> anyhow::Result<Scenario> {
    s.validate()
        .map_err(|e| shell::exit::config_err("scenario", e))?;
    Ok(s)
}

/// The least time (s) the plant's watchdog waits beyond the playout delay.
pub const WATCHDOG_MARGIN: f64 = 0.5;

/// What every cell's runs share: the scenarios, each one's playout delay, and the
/// speed-scaling tolerance tuned per loop and scenario.
struct Cx {
    scenarios: Vec<ArenaScenario>,
    playout: Vec<f64>,
    loops: Vec<LoopMode>,
    /// `[loop][scenario]`; before the sweep, the default.
    speed: Vec<Vec<f64>>,
}

/// A cell: loop, scenario and compensator (indices into `Cx::loops`, `Cx::scenarios` and
/// the compensators).
type CellId = (usize, usize, usize);

/// The scenario of a cell's run.
fn cell_scenario(cx: &Cx, l: usize, s: usize, mw: MiddlewareKind, seed: u64) -> Scenario {
    let mut sc = Scenario::default();
    cx.scenarios[s].law.apply(&mut sc);
    set_loop(&mut sc, cx.loops[l], mw, cx.playout[s], cx.speed[l][s]);
    sc.seed = seed;
    sc
}

/// Compensator `mw` in loop `lp`, with the playout delay `playout` and the speed
/// tolerance `speed`.
fn set_loop(s: &mut Scenario, lp: LoopMode, mw: MiddlewareKind, playout: f64, speed: f64) {
    s.plant.loop_mode = lp;
    s.controller.middleware = mw;
    if mw == MiddlewareKind::SPEED {
        s.controller.speed_tolerance = speed;
    }
    if mw == MiddlewareKind::PLAYOUT {
        s.controller.playout_delay = playout;
        // The buffer holds commands on purpose: the watchdog must outlast it.
        if playout + WATCHDOG_MARGIN > s.plant.watchdog {
            s.plant.watchdog = playout + WATCHDOG_MARGIN;
        }
    }
}

/// A reference row's scenario: no network delay, middleware `mw`, then `f`.
fn zero_delay(mw: MiddlewareKind, f: impl FnOnce(&mut Scenario)) -> Scenario {
    let mut s = Scenario::default();
    s.network.rtt = RttSpec::None;
    s.controller.middleware = mw;
    f(&mut s);
    s
}

/// The compensator's own zero-delay run in loop `l` (no network delay; the playout buffer
/// at the zero-delay law's quantile, 0).
fn zero_delay_scenario(cx: &Cx, l: usize, mw: MiddlewareKind) -> Scenario {
    let mut s = Scenario::default();
    s.network.rtt = RttSpec::None;
    set_loop(&mut s, cx.loops[l], mw, 0.0, cx.speed[l][0]);
    s
}

/// The speed-scaling tolerance of [`SPEED_TOLERANCES`] with the lowest mean J over
/// `tune_runs` seeds of their own, per loop and scenario.
fn tune_speed(cx: &Cx, scens: &[usize], args: &Args) -> anyhow::Result<Vec<Vec<f64>>> {
    let n = args.tune_runs.max(1);
    let jobs: Vec<(usize, usize, usize, u64)> = (0..cx.loops.len())
        .flat_map(|l| {
            scens.iter().flat_map(move |&s| {
                (0..SPEED_TOLERANCES.len()).flat_map(move |t| (0..n).map(move |k| (l, s, t, k)))
            })
        })
        .collect();
    let done = pool::map(
        "arena (speed sweep)",
        &jobs,
        args.common.threads(),
        args.common.quiet,
        |&(l, s, t, k)| {
            let mut sc = Scenario::default();
            cx.scenarios[s].law.apply(&mut sc);
            let mw = MiddlewareKind::SPEED;
            set_loop(&mut sc, cx.loops[l], mw, cx.playout[s], SPEED_TOLERANCES[t]);
            sc.seed = args.common.seed + TUNE_SEED_BASE + k;
            sim_run(sc)
        },
    )?;
    let mut best = cx.speed.clone();
    for (l, row) in best.iter_mut().enumerate() {
        for &s in scens {
            let mean = |t: usize| {
                let v: Vec<f64> = jobs
                    .iter()
                    .zip(&done)
                    .filter(|(j, _)| (j.0, j.1, j.2) == (l, s, t))
                    .map(|(_, r)| r.j)
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let t = (0..SPEED_TOLERANCES.len())
                .min_by(|&a, &b| mean(a).total_cmp(&mean(b)))
                .unwrap_or(0);
            row[s] = SPEED_TOLERANCES[t];
        }
    }
    Ok(best)
}

/// The host-timing perturbations of the twin check (s): a real run's datagrams and
/// timers land a fraction of a millisecond off their virtual instants.
pub const TWIN_PERTURBATIONS: [f64; 4] = [1e-4, 2e-4, 3e-4, 5e-4];

/// `s` with every delay of the loop `delta` longer: the extra delay of the law, and the
/// playout buffer's delay where there is one.
fn perturbed(mut s: Scenario, delta: f64) -> Scenario {
    s.network.extra_delay += delta;
    if s.controller.middleware == MiddlewareKind::PLAYOUT {
        s.controller.playout_delay += delta;
    }
    s
}

/// The runs of cell `id` among `jobs` (cell, seed offset) and their results `done`: seed
/// offset and result.
fn of_cell<'a>(
    jobs: &'a [(CellId, u64)],
    done: &'a [RunResult],
    id: CellId,
) -> impl Iterator<Item = (u64, &'a RunResult)> {
    jobs.iter()
        .zip(done)
        .filter(move |(j, _)| j.0 == id)
        .map(|(j, r)| (j.1, r))
}

/// One line of `arena.csv`.
fn csv_row(csv: &mut String, cell: &Cell, seed: u64, r: &RunResult) {
    let pred = r.pred.map_or(String::new(), |p| p.to_string());
    let _ = writeln!(
        csv,
        "{},{},{},{},{seed},{},{},{},{},{},{},{pred}",
        cell.compensator,
        cell.scenario,
        cell.mode,
        cell.lp,
        r.reached,
        r.j,
        r.j1,
        r.j2,
        r.rms,
        r.worst
    );
}

/// The twin agreement of one cell: its real runs (seeds `k` = 0, 1, ... from `--seed`)
/// against the virtual-time runs of the same seeds and against all of them (`sims`: seed
/// offset and result), and against the same seeds' virtual runs with every delay
/// perturbed by [`TWIN_PERTURBATIONS`] (`jittered`). A loop that amplifies small timing
/// differences scatters its real runs around their virtual twins; the perturbed twins show
/// by how much, in virtual time.
fn twin<'a>(
    mw: &MiddlewareKind,
    scenario: &str,
    real: &[RunResult],
    sims: impl Iterator<Item = (u64, &'a RunResult)>,
    jittered: &[f64],
) -> Value {
    let sims: Vec<(u64, f64)> = sims.map(|(k, r)| (k, r.j)).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let jr: Vec<f64> = real.iter().map(|r| r.j).collect();
    let m = real.len() as u64;
    let same: Vec<f64> = sims.iter().filter(|(k, _)| *k < m).map(|s| s.1).collect();
    let all: Vec<f64> = sims.iter().map(|s| s.1).collect();
    let (jr_mean, same_mean, all_mean) = (mean(&jr), mean(&same), mean(&all));
    json!({
        "compensator": mw.to_string(), "scenario": scenario, "real_runs": real.len(),
        "j_real_mean": jr_mean,
        "j_real_min": jr.iter().copied().fold(f64::INFINITY, f64::min),
        "j_real_max": jr.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        "j_sim_same_seeds": same_mean, "j_sim_mean": all_mean,
        "real_vs_same_seeds": jr_mean / same_mean - 1.0,
        "real_vs_sim_mean": jr_mean / all_mean - 1.0,
        "j_sim_perturbed_mean": mean(jittered),
        "j_sim_perturbed_min": jittered.iter().copied().fold(f64::INFINITY, f64::min),
        "j_sim_perturbed_max": jittered.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        "real_vs_perturbed": jr_mean / mean(jittered) - 1.0,
    })
}

/// The cells of `mode` from `jobs` and their results, each with its zero-delay J.
fn cells_of(
    cx: &Cx,
    comps: &[MiddlewareKind],
    jobs: &[(CellId, u64)],
    done: &[RunResult],
    zero: &[Vec<f64>],
    mode: &'static str,
) -> Vec<Cell> {
    let mut ids: Vec<CellId> = jobs.iter().map(|j| j.0).collect();
    ids.dedup();
    ids.into_iter()
        .map(|(l, s, c)| {
            let (seeds, runs): (Vec<u64>, Vec<RunResult>) =
                of_cell(jobs, done, (l, s, c)).map(|(k, r)| (k, *r)).unzip();
            Cell {
                compensator: comps[c].to_string(),
                scenario: cx.scenarios[s].name.clone(),
                mode,
                lp: cx.loops[l].to_string(),
                runs,
                seeds,
                zero_delay_j: Some(zero[l][c]),
                paired: None,
            }
        })
        .collect()
}

pub fn main(args: Args) -> anyhow::Result<()> {
    let out = args.common.out_dir("arena")?;
    let runs = args.runs.max(1);
    let seed0 = args.common.seed;
    let mut cx = context(&args, &out)?;
    let (zero, mean_rtt, hold) = references()?;
    let comps: Vec<MiddlewareKind> = if args.compensators.is_empty() {
        compensators()
    } else {
        args.compensators.clone()
    };
    let scens: Vec<usize> = (0..cx.scenarios.len()).collect();
    if comps.contains(&MiddlewareKind::SPEED) {
        cx.speed = tune_speed(&cx, &scens, &args)?;
    }
    let cells_ids: Vec<CellId> = (0..cx.loops.len())
        .flat_map(|l| {
            let n = comps.len();
            scens
                .iter()
                .flat_map(move |&s| (0..n).map(move |c| (l, s, c)))
        })
        .collect();
    for &(l, s, c) in &cells_ids {
        resolve(validated(cell_scenario(&cx, l, s, comps[c], seed0))?)?;
    }
    let p = Plan {
        args: &args,
        cx: &cx,
        comps: &comps,
        out: &out,
    };
    let zero_j = own_zero_delay(&p)?;
    let jobs: Vec<(CellId, u64)> = cells_ids
        .iter()
        .flat_map(|&id| (0..runs).map(move |k| (id, k)))
        .collect();
    let done = pool::map(
        "arena",
        &jobs,
        args.common.threads(),
        args.common.quiet,
        |&((l, s, c), k)| sim_run(cell_scenario(p.cx, l, s, p.comps[c], seed0 + k)),
    )?;
    let mut cells = vec![Cell {
        compensator: "hold (reference)".into(),
        scenario: format!("zero delay, one command per {:.1} ms", mean_rtt * 1e3),
        mode: "sim",
        lp: LoopMode::StopAndWait.to_string(),
        runs: vec![hold],
        seeds: vec![0],
        zero_delay_j: None,
        paired: None,
    }];
    cells.extend(cells_of(p.cx, p.comps, &jobs, &done, &zero_j, "sim"));
    let (real_cells, twins) = real_part(&p, &cells_ids, (&jobs, &done), &zero_j)?;
    cells.extend(real_cells);
    pair_with_best(&mut cells);
    write_outputs(&p, &cells, twins, &zero, mean_rtt, &scens)
}

/// One arena run's fixed parts: its flags, scenarios and loops, compensators and output
/// folder.
struct Plan<'a> {
    args: &'a Args,
    cx: &'a Cx,
    comps: &'a [MiddlewareKind],
    out: &'a FsPath,
}

/// The scenarios (their laws written into `OUT/laws/`), each one's playout delay, the
/// loops, and the default speed tolerance before the sweep.
fn context(args: &Args, out: &FsPath) -> anyhow::Result<Cx> {
    let laws = out.join("laws");
    std::fs::create_dir_all(&laws)?;
    for (name, text) in LAWS {
        write(&laws, name, text)?;
    }
    let scenarios = self::scenarios(&laws, &args.laws, &args.scenarios)?;
    let playout: Vec<f64> = scenarios
        .iter()
        .map(|s| law_quantile(s, args.playout_quantile))
        .collect::<anyhow::Result<_>>()?;
    let default_speed = common::scenario::Scenario::default()
        .controller
        .speed_tolerance;
    let loops = args.loops.clone();
    let speed = vec![vec![default_speed; scenarios.len()]; loops.len()];
    Ok(Cx {
        scenarios,
        playout,
        loops,
        speed,
    })
}

/// The reference rows: no delay; the iSpace law's mean RTT; no delay with one command per
/// mean RTT (`hold`).
fn references() -> anyhow::Result<(RunResult, f64, RunResult)> {
    // Reference rows: no delay; no delay with one command per mean iSpace RTT.
    let zero = sim_run(zero_delay(MiddlewareKind::NONE, |_| {}))?;
    let mean_rtt = {
        let r = resolve(validated(Scenario::default())?)?;
        let mut m = r.network_config().rtt_model()?;
        let n = 200_000;
        ((0..n).map(|_| m.next_rtt()).sum::<f64>() / n as f64 * 1e4).round() / 1e4
    };
    let hold = sim_run(zero_delay(MiddlewareKind::HOLD, |s| {
        s.controller.playout_delay = mean_rtt
    }))?;
    Ok((zero, mean_rtt, hold))
}

/// Each compensator's own zero-delay J, `[loop][compensator]`.
fn own_zero_delay(p: &Plan) -> anyhow::Result<Vec<Vec<f64>>> {
    let zero_jobs: Vec<(usize, usize)> = (0..p.cx.loops.len())
        .flat_map(|l| (0..p.comps.len()).map(move |c| (l, c)))
        .collect();
    let zero_done = pool::map(
        "arena (zero delay)",
        &zero_jobs,
        p.args.common.threads(),
        p.args.common.quiet,
        |&(l, c)| sim_run(zero_delay_scenario(p.cx, l, p.comps[c])),
    )?;
    let mut zero_j = vec![vec![f64::NAN; p.comps.len()]; p.cx.loops.len()];
    for (&(l, c), r) in zero_jobs.iter().zip(&zero_done) {
        zero_j[l][c] = r.j;
    }
    Ok(zero_j)
}

/// The real-UDP cells and their twins: each real cell against the virtual runs `virt`
/// (jobs and results) of the same seeds, of all seeds, and of the same seeds perturbed.
fn real_part(
    p: &Plan,
    cells_ids: &[CellId],
    (jobs, done): (&[(CellId, u64)], &[RunResult]),
    zero_j: &[Vec<f64>],
) -> anyhow::Result<(Vec<Cell>, Vec<Value>)> {
    let seed0 = p.args.common.seed;
    let real_jobs: Vec<(CellId, u64)> = cells_ids
        .iter()
        .filter(|id| p.cx.scenarios[id.1].real)
        .flat_map(|&id| (0..p.args.real_runs).map(move |k| (id, k)))
        .collect();
    // The virtual twins of the real runs, each perturbed by a host-sized delay.
    let jitter_jobs: Vec<(CellId, u64, f64)> = real_jobs
        .iter()
        .flat_map(|&(id, k)| TWIN_PERTURBATIONS.map(|d| (id, k, d)))
        .collect();
    let jitter_done = pool::map(
        "arena (twins)",
        &jitter_jobs,
        p.args.common.threads(),
        p.args.common.quiet,
        |&((l, s, c), k, d)| {
            sim_run(perturbed(
                cell_scenario(p.cx, l, s, p.comps[c], seed0 + k),
                d,
            ))
        },
    )?;
    let real_done = pool::map(
        "arena (real)",
        &real_jobs,
        p.args.real_jobs,
        p.args.common.quiet,
        |&((l, s, c), k)| {
            let (sc, mw, lp) = (&p.cx.scenarios[s], p.comps[c], p.cx.loops[l]);
            let name = format!("real_{lp}_{}_{mw}_{}", sc.name, seed0 + k).replace(['+', '%'], "p");
            real_run(p.out, &name, cell_scenario(p.cx, l, s, mw, seed0 + k))
        },
    )?;
    let real_cells = cells_of(p.cx, p.comps, &real_jobs, &real_done, zero_j, "real");
    let twins: Vec<Value> = real_cells
        .iter()
        .map(|rc| {
            let id = cells_ids[cells_ids
                .iter()
                .position(|&(l, s, c)| {
                    p.cx.loops[l].to_string() == rc.lp
                        && p.cx.scenarios[s].name == rc.scenario
                        && p.comps[c].to_string() == rc.compensator
                })
                .unwrap_or(0)];
            let jittered: Vec<f64> = jitter_jobs
                .iter()
                .zip(&jitter_done)
                .filter(|(j, _)| j.0 == id)
                .map(|(_, r)| r.j)
                .collect();
            let mut t = twin(
                &p.comps[id.2],
                &rc.scenario,
                &rc.runs,
                of_cell(jobs, done, id),
                &jittered,
            );
            t["loop"] = json!(rc.lp);
            t
        })
        .collect();
    Ok((real_cells, twins))
}

/// `arena.json`, `arena.csv`, `arena.md` and `arena.svg`, and the table (or the JSON) on
/// stdout.
fn write_outputs(
    p: &Plan,
    cells: &[Cell],
    twins: Vec<Value>,
    zero: &RunResult,
    mean_rtt: f64,
    scens: &[usize],
) -> anyhow::Result<()> {
    let mut csv = String::from(
        "compensator,scenario,mode,loop,seed,reached,j,j1,j2,rms_m,worst_m,prediction_error_m\n",
    );
    for c in &cells[1..] {
        for (k, r) in c.seeds.iter().zip(&c.runs) {
            csv_row(&mut csv, c, p.args.common.seed + k, r);
        }
    }
    let rms0 = zero.rms;
    let speed_tuned: Vec<Value> = p
        .cx
        .loops
        .iter()
        .enumerate()
        .flat_map(|(l, lp)| {
            let cx = p.cx;
            scens.iter().map(move |&s| {
                json!({"loop": lp.to_string(), "scenario": cx.scenarios[s].name, "speed_tolerance_m": cx.speed[l][s]})
            })
        })
        .collect();
    let result = json!({
        "zero_delay": {"rms_m": zero.rms, "j1": zero.j1, "j2_s": zero.j2},
        "cells": cells.iter().map(|c| c.json(rms0)).collect::<Vec<_>>(),
        "twins": twins,
        "speed_tolerance": speed_tuned,
    });
    let md = table(&result, p.args, p.cx, mean_rtt);
    write(p.out, "arena.json", &serde_json::to_string_pretty(&result)?)?;
    write(p.out, "arena.csv", &csv)?;
    write(p.out, "arena.md", &md)?;
    write(p.out, "arena.svg", &boxplot(cells, &p.cx.scenarios))?;
    if p.args.json {
        super::print(&format!("{}\n", serde_json::to_string_pretty(&result)?))?;
    } else {
        super::print(&md)?;
        super::print(&format!("output: {}\n", p.out.display()))?;
    }
    Ok(())
}

/// The markdown table of `result` (the `--json` value), with the twin agreement.
fn table(result: &Value, args: &Args, cx: &Cx, mean_rtt: f64) -> String {
    let mut md = preamble(result, args, cx, mean_rtt);
    let cells = result["cells"].as_array().cloned().unwrap_or_default();
    cell_rows(&mut md, &cells);
    watchdog_rows(&mut md, &cells);
    twin_rows(&mut md, result, args);
    md
}

/// The title (the command), the zero-delay run, the playout delays, the hold interval,
/// the tuned speed tolerances and how to read the verdict.
fn preamble(result: &Value, args: &Args, cx: &Cx, mean_rtt: f64) -> String {
    let z = &result["zero_delay"];
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Compensator arena (`ispace lab arena --runs {} --real-runs {} --seed {}{}`)\n",
        args.runs,
        args.real_runs,
        args.common.seed,
        subset_flags(args)
    );
    let _ = writeln!(
        md,
        "Zero-delay run: RMS cross-track {:.2} mm, J1 {:.4} m s, J2 {:.2} s (J = 1 by construction). \
         Playout delays (quantile {} of each law): {}. Hold interval: {:.1} ms (the iSpace law's mean).\n",
        z["rms_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
        z["j1"].as_f64().unwrap_or(f64::NAN),
        z["j2_s"].as_f64().unwrap_or(f64::NAN),
        args.playout_quantile,
        cx.scenarios
            .iter()
            .zip(&cx.playout)
            .map(|(s, d)| format!("{} {:.0} ms", s.name, d * 1e3))
            .collect::<Vec<_>>()
            .join(", "),
        mean_rtt * 1e3
    );
    let tuned: Vec<String> = result["speed_tolerance"]
        .as_array()
        .map_or(&[][..], |v| v)
        .iter()
        .map(|t| {
            format!(
                "{} {} {:.3} m",
                t["loop"].as_str().unwrap_or(""),
                t["scenario"].as_str().unwrap_or(""),
                t["speed_tolerance_m"].as_f64().unwrap_or(f64::NAN)
            )
        })
        .collect();
    if !tuned.is_empty() {
        let _ = writeln!(
            md,
            "Speed-scaling tolerance, the best of {:?} m per loop and law on seeds of their own: {}.\n",
            SPEED_TOLERANCES,
            tuned.join(", ")
        );
    }
    let _ = writeln!(
        md,
        "J = 1 is the zero-delay stop-and-wait QC loop's cost, not a bound. The verdict pairs each cell with the \
         lowest mean J of its loop, scenario and mode seed by seed: `tie` when the 95 % interval of the difference holds 0.\n"
    );
    md
}

/// One row per cell.
fn cell_rows(md: &mut String, cells: &[Value]) {
    let _ = writeln!(
        md,
        "| loop | scenario | compensator | mode | runs | completion | J mean [95 % CI] | own zero-delay J | J / own J0 | J - best's, paired [95 % CI] | verdict | J p90 | J1 mean | J2 mean (s) | RMS/RMS0 p50 | p90 | worst (mm) | pred. err. p50 (mm) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for c in cells {
        let vs = versus_best(c);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.1} % | {} {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} | {} |",
            c["loop"].as_str().unwrap_or(""),
            c["scenario"].as_str().unwrap_or(""),
            c["compensator"].as_str().unwrap_or(""),
            c["mode"].as_str().unwrap_or(""),
            c["runs"],
            c["completion"].as_f64().unwrap_or(0.0) * 100.0,
            f(c, "j_mean", 3),
            ci(&c["j_ci95"]),
            f(c, "zero_delay_j", 3),
            f(c, "j_over_zero_delay", 3),
            vs,
            verdict(c),
            f(c, "j_p90", 3),
            f(c, "j1_mean", 4),
            f(c, "j2_mean", 2),
            f(c, "rms_ratio_p50", 2),
            f(c, "rms_ratio_p90", 2),
            c["worst_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
            f(c, "prediction_error_mm", 1),
        );
    }
}

/// The cells in which the watchdog stopped the robot or it moved over 1 s unattended.
fn watchdog_rows(md: &mut String, cells: &[Value]) {
    let stopped: Vec<String> = cells
        .iter()
        .filter(|c| {
            c["mode"] == "sim"
                && (c["watchdog_stops_mean"].as_f64() > Some(0.0)
                    || c["unattended_max_s"].as_f64() > Some(1.0))
        })
        .map(|c| {
            format!(
                "| {} | {} | {} | {:.1} % | {} | {} |",
                c["loop"].as_str().unwrap_or(""),
                c["scenario"].as_str().unwrap_or(""),
                c["compensator"].as_str().unwrap_or(""),
                c["completion"].as_f64().unwrap_or(0.0) * 100.0,
                f(c, "watchdog_stops_mean", 2),
                f(c, "unattended_max_s", 2),
            )
        })
        .collect();
    if !stopped.is_empty() {
        let _ = writeln!(
            md,
            "\nThe watchdog at work (every cell in which it stopped the robot or the robot moved over 1 s unattended; the longest stretch \
             the robot moved after the last command reached the plant, over all runs):\n\n\
             | loop | scenario | compensator | completion | watchdog stops per run | longest unattended motion (s) |\n\
             |---|---|---|---|---|---|\n{}",
            stopped.join("\n")
        );
    }
}

/// The twin agreement of the real cells.
fn twin_rows(md: &mut String, result: &Value, args: &Args) {
    let twins: Vec<String> = result["twins"]
        .as_array()
        .map_or(&[][..], |v| v)
        .iter()
        .map(|t| {
            let n = |k: &str| t[k].as_f64().unwrap_or(f64::NAN);
            format!(
                "| {} | {} | {} | {} | {:.3} ({:.3}-{:.3}) | {:.3} | {:+.1} % | {:.3} | {:+.1} % | {:.3} ({:.3}-{:.3}) | {:+.1} % |",
                t["loop"].as_str().unwrap_or(""),
                t["scenario"].as_str().unwrap_or(""),
                t["compensator"].as_str().unwrap_or(""),
                t["real_runs"],
                n("j_real_mean"),
                n("j_real_min"),
                n("j_real_max"),
                n("j_sim_same_seeds"),
                n("real_vs_same_seeds") * 100.0,
                n("j_sim_mean"),
                n("real_vs_sim_mean") * 100.0,
                n("j_sim_perturbed_mean"),
                n("j_sim_perturbed_min"),
                n("j_sim_perturbed_max"),
                n("real_vs_perturbed") * 100.0,
            )
        })
        .collect();
    if !twins.is_empty() {
        let _ = writeln!(
            md,
            "\nTwin agreement (mean J over real UDP against virtual time: the same seeds, all {} seeds, \
             and the same seeds with every delay {} ms longer):\n\n\
             | loop | scenario | compensator | real runs | J real mean (min-max) | J sim, same seeds | real / sim - 1 | J sim, all seeds | real / sim - 1 | J sim, perturbed (min-max) | real / perturbed - 1 |\n\
             |---|---|---|---|---|---|---|---|---|---|---|\n{}",
            args.runs,
            TWIN_PERTURBATIONS.map(|d| format!("{}", d * 1e3)).join(", "),
            twins.join("\n")
        );
    }
}

/// Box plots of J (log scale): one panel per scenario, one box per compensator (whiskers
/// p10-p90, box p25-p75, line p50).
fn boxplot(cells: &[Cell], scenarios: &[ArenaScenario]) -> String {
    let (pw, ph, top, left) = (220.0, 260.0, 40.0, 50.0);
    let sims: Vec<&Cell> = cells
        .iter()
        .filter(|c| c.mode == "sim" && c.runs.len() > 1)
        .collect();
    let w = left + pw * scenarios.len() as f64 + 20.0;
    let (lo, hi) = (0.5f64.log10(), 500f64.log10());
    let y = |j: f64| top + ph * (1.0 - (j.max(0.5).log10() - lo) / (hi - lo));
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        top + ph + 90.0
    );
    for j in [0.5, 1.0, 2.0, 5.0, 10.0, 50.0, 100.0, 500.0] {
        let (yj, x1, xt, yt) = (y(j), w - 20.0, left - 4.0, y(j) + 4.0);
        let _ = writeln!(
            s,
            "<line x1=\"{left}\" x2=\"{x1}\" y1=\"{yj}\" y2=\"{yj}\" stroke=\"#ddd\"/>\
             <text x=\"{xt}\" y=\"{yt}\" text-anchor=\"end\">{j}</text>"
        );
    }
    let _ = writeln!(s, "<text x=\"10\" y=\"20\">J (log scale) per compensator and scenario; box p25-p75, whiskers p10-p90, line p50</text>");
    for (k, sc) in scenarios.iter().enumerate() {
        let x0 = left + pw * k as f64;
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
            x0 + pw / 2.0,
            top + ph + 70.0,
            sc.name
        );
        let mine: Vec<&&Cell> = sims.iter().filter(|c| c.scenario == sc.name).collect();
        let bw = pw / (mine.len().max(1) as f64 + 1.0);
        for (i, c) in mine.iter().enumerate() {
            let mut v = c.col(|r| r.j);
            v.sort_by(f64::total_cmp);
            let p = |q: f64| y(quantile_sorted(&v, q));
            let x = x0 + bw * (i as f64 + 0.5);
            let xm = x + bw * 0.4;
            let (p10, p25, p50, p75, p90) = (p(0.1), p(0.25), p(0.5), p(0.75), p(0.9));
            let (bx, x1) = (bw * 0.8, x + bw * 0.8);
            let bh = (p25 - p75).max(0.5);
            let _ = writeln!(
                s,
                "<line x1=\"{xm}\" x2=\"{xm}\" y1=\"{p10}\" y2=\"{p90}\" stroke=\"black\"/>\n\
                 <rect x=\"{x}\" y=\"{p75}\" width=\"{bx}\" height=\"{bh}\" fill=\"#9cf\" stroke=\"black\"/>\n\
                 <line x1=\"{x}\" x2=\"{x1}\" y1=\"{p50}\" y2=\"{p50}\" stroke=\"black\" stroke-width=\"2\"/>"
            );
            let _ = writeln!(
                s,
                "<text transform=\"translate({},{}) rotate(60)\">{} ({})</text>",
                xm,
                top + ph + 6.0,
                c.compensator,
                if c.lp == "periodic" { "P" } else { "S" }
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(j: f64) -> RunResult {
        RunResult {
            reached: true,
            j,
            j1: 0.0,
            j2: 0.0,
            rms: 0.0,
            worst: 0.0,
            pred: None,
            unattended: 0.0,
            watchdog_stops: 0,
        }
    }

    #[test]
    fn a_twin_compares_the_real_runs_with_their_own_seeds_and_with_all() {
        let real = [run(2.0), run(4.0)];
        let sims: Vec<RunResult> = [1.0, 3.0, 5.0, 7.0].map(run).to_vec();
        let t = twin(
            &MiddlewareKind::GSM_PLUS,
            "ispace",
            &real,
            sims.iter().enumerate().map(|(k, r)| (k as u64, r)),
            &[1.5, 2.5, 3.5],
        );
        assert_eq!(t["real_runs"], 2);
        assert_eq!(
            (t["j_real_min"].as_f64(), t["j_real_max"].as_f64()),
            (Some(2.0), Some(4.0))
        );
        assert_eq!(t["j_sim_same_seeds"].as_f64(), Some(2.0));
        assert_eq!(t["real_vs_same_seeds"].as_f64(), Some(0.5));
        assert_eq!(t["j_sim_mean"].as_f64(), Some(4.0));
        assert_eq!(t["real_vs_sim_mean"].as_f64(), Some(-0.25));
        assert_eq!(t["j_sim_perturbed_mean"].as_f64(), Some(2.5));
        assert_eq!(t["j_sim_perturbed_max"].as_f64(), Some(3.5));
    }

    #[test]
    fn a_perturbation_lengthens_every_delay_of_the_loop() {
        let base = Scenario {
            seed: 1,
            ..Scenario::default()
        };
        let mut want = base.clone();
        want.network.extra_delay = 1e-4;
        assert_eq!(perturbed(base, 1e-4), want);
        let mut buffered = Scenario::default();
        buffered.network.extra_delay = 0.35;
        buffered.controller.middleware = MiddlewareKind::PLAYOUT;
        buffered.controller.playout_delay = 0.622;
        let mut want = buffered.clone();
        want.network.extra_delay = 0.35 + 1e-4;
        want.controller.playout_delay = 0.622 + 1e-4;
        assert_eq!(perturbed(buffered, 1e-4), want);
    }

    /// Every cell's scenario, built as a value, is the one `ispace sim` runs with the
    /// cell's flags: the law's, `--loop`, `--middleware`, the compensator's own, `--seed`.
    #[test]
    fn a_cell_is_the_scenario_of_its_flags() {
        let laws = FsPath::new("/laws");
        let user = [("mine".to_string(), "const:0.2".to_string())];
        let scens = scenarios(laws, &user, &[]).unwrap();
        let law_flags = |name: &str| -> Vec<String> {
            let hist = |f: &str| vec!["--rtt".into(), format!("hist:{}", laws.join(f).display())];
            match name {
                "ispace" => vec![],
                "ispace+0.35s" => vec!["--extra-delay".into(), "0.35".into()],
                "600ms" => hist("rtt_600ms_hist.csv"),
                "ispace+ge1%" => vec!["--gilbert".into(), "0.00505,0.5".into()],
                "heavy-tail" => hist("rtt_heavy_hist.csv"),
                "regimes" => vec!["--rtt".into(), "builtin:regimes".into()],
                "mine" => vec!["--rtt".into(), "const:0.2".into()],
                other => panic!("no flags written for {other}"),
            }
        };
        let cx = Cx {
            playout: (0..scens.len()).map(|i| 0.25 + 0.125 * i as f64).collect(),
            scenarios: scens,
            loops: vec![LoopMode::StopAndWait, LoopMode::Periodic],
            speed: vec![vec![0.03; 7], vec![0.045; 7]],
        };
        for (l, lp) in cx.loops.iter().enumerate() {
            for (s, sc) in cx.scenarios.iter().enumerate() {
                for mw in compensators() {
                    let mut f = law_flags(&sc.name);
                    f.extend(["--loop".into(), lp.to_string()]);
                    f.extend(["--middleware".into(), mw.to_string()]);
                    if mw == MiddlewareKind::SPEED {
                        f.extend(["--speed-tolerance".into(), cx.speed[l][s].to_string()]);
                    }
                    if mw == MiddlewareKind::PLAYOUT {
                        let d = cx.playout[s];
                        f.extend(["--playout-delay".into(), d.to_string()]);
                        if d + WATCHDOG_MARGIN > Scenario::default().plant.watchdog {
                            f.extend(["--watchdog".into(), (d + WATCHDOG_MARGIN).to_string()]);
                        }
                    }
                    f.extend(["--seed".into(), "7".into()]);
                    let want = crate::lab::scenario(&f).unwrap();
                    assert_eq!(
                        cell_scenario(&cx, l, s, mw, 7),
                        want,
                        "{lp} {} {mw}",
                        sc.name
                    );
                }
            }
        }
    }
}
