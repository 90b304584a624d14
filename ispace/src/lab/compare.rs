//! `ispace lab compare`: Chapter V in one table. Set A (no delay; iSpace delay without and
//! with the 2-D GSM), Set A + 0.35 s, Set B (1-D tables, kappa fixed), Set C (1-D tables,
//! tau fixed), and the improved middleware `gsm+` and the Vector Pursuit tracker (with the
//! GSM) on Set A and A + 0.35 s, each beside the
//! dissertation's Chapter V values. Every row is the mean over `--seeds` seeds of
//! the delay model; the figures and trajectory CSVs are of the first seed.

use super::{fig, patched, pool, resolve, write, write_scenario, Common};
use crate::sim::simulate;
use common::gsm::{FpSource, GainTable};
use common::plant_core::{PlantSummary, TrajectoryRow};
use common::rtt::RttSpec;
use common::scenario::{MiddlewareKind, Scenario, TrackerName};
use std::fmt::Write as _;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[command(flatten)]
    pub common: Common,
    /// Seeds per row (mean reported; the spread is in compare.csv).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// Extra `ispace sim` options for every run (e.g. "--fp-source reference").
    #[arg(long, allow_hyphen_values = true)]
    pub sim_args: Option<String>,
    /// The loop every run uses: stop-and-wait or periodic (docs/RESULTS.md compares both
    /// with the dissertation's tables).
    #[arg(long = "loop", value_parser = |s: &str| s.parse::<common::plant_core::LoopMode>())]
    pub loop_mode: Option<common::plant_core::LoopMode>,
}

/// One row of the table: what to run and what the dissertation published (J1, J2, J).
pub struct Row {
    pub set: &'static str,
    pub label: &'static str,
    /// The row's settings, applied onto the default scenario (the user's `--sim-args`
    /// override them).
    pub apply: fn(&mut Scenario),
    pub published: Option<[f64; 3]>,
}

/// The row of [`ROWS`] the default weights of J are normalised on (no delay, no
/// middleware, the builtin path: `common::plant_core::DEFAULT_WEIGHTS`).
pub const BASELINE: usize = 0;

pub const ROWS: &[Row] = &[
    Row {
        set: "A",
        label: "no delay, no GSM",
        apply: |s| {
            s.network.rtt = RttSpec::None;
            s.controller.middleware = MiddlewareKind::NONE;
        },
        published: Some([0.0564, 18.3654, 1.00]),
    },
    Row {
        set: "A",
        label: "iSpace delay, no GSM",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::NONE;
        },
        published: Some([0.6022, 28.7812, 6.12]),
    },
    Row {
        set: "A",
        label: "iSpace delay, GSM (2-D table)",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
        },
        published: Some([0.0746, 21.1533, 1.24]),
    },
    Row {
        set: "A",
        label: "iSpace delay, GSM + model FP",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
            s.controller.fp_source = FpSource::Model;
        },
        published: None,
    },
    Row {
        set: "A",
        label: "iSpace delay, GSM + look-ahead GS",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
            s.controller.gs_look_ahead = true;
        },
        published: None,
    },
    Row {
        set: "A",
        label: "iSpace delay, gsm+ (model FP + look-ahead GS)",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM_PLUS;
        },
        published: None,
    },
    Row {
        set: "A",
        label: "iSpace delay, GSM, Vector Pursuit tracker",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
            s.controller.tracker.kind = TrackerName::Vp;
        },
        published: None,
    },
    Row {
        set: "A+0.35",
        label: "delay + 0.35 s, no GSM",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::NONE;
            s.network.extra_delay = 0.35;
        },
        published: Some([10.4125, 141.7000, 96.16]),
    },
    Row {
        set: "A+0.35",
        label: "delay + 0.35 s, GSM",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
            s.network.extra_delay = 0.35;
        },
        published: Some([0.2038, 46.6640, 3.08]),
    },
    Row {
        set: "A+0.35",
        label: "delay + 0.35 s, GSM + model FP",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
            s.controller.fp_source = FpSource::Model;
            s.network.extra_delay = 0.35;
        },
        published: None,
    },
    Row {
        set: "A+0.35",
        label: "delay + 0.35 s, GSM + look-ahead GS",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
            s.controller.gs_look_ahead = true;
            s.network.extra_delay = 0.35;
        },
        published: None,
    },
    Row {
        set: "A+0.35",
        label: "delay + 0.35 s, gsm+ (model FP + look-ahead GS)",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM_PLUS;
            s.network.extra_delay = 0.35;
        },
        published: None,
    },
    Row {
        set: "A+0.35",
        label: "delay + 0.35 s, GSM, Vector Pursuit tracker",
        apply: |s| {
            s.controller.middleware = MiddlewareKind::GSM;
            s.controller.tracker.kind = TrackerName::Vp;
            s.network.extra_delay = 0.35;
        },
        published: None,
    },
    Row {
        set: "B",
        label: "GSM, 1-D table, kappa = 0.0",
        apply: |s| {
            s.controller.gain_table = GainTable::KappaFixed(0.0);
        },
        published: Some([0.0772, 20.1441, 1.23]),
    },
    Row {
        set: "B",
        label: "GSM, 1-D table, kappa = 1.8573",
        apply: |s| {
            s.controller.gain_table = GainTable::KappaFixed(1.8573);
        },
        published: Some([0.0687, 22.0942, 1.21]),
    },
    Row {
        set: "B",
        label: "GSM, 1-D table, kappa = 11.5607",
        apply: |s| {
            s.controller.gain_table = GainTable::KappaFixed(11.5607);
        },
        published: Some([0.3760, 94.2455, 5.90]),
    },
    Row {
        set: "C",
        label: "GSM, 1-D table, tau = 210.0 ms",
        apply: |s| {
            s.controller.gain_table = GainTable::TauFixed(0.2100);
        },
        published: Some([0.0933, 21.1110, 1.40]),
    },
    Row {
        set: "C",
        label: "GSM, 1-D table, tau = 236.9 ms",
        apply: |s| {
            s.controller.gain_table = GainTable::TauFixed(0.2369);
        },
        published: Some([0.0940, 22.1754, 1.44]),
    },
    Row {
        set: "C",
        label: "GSM, 1-D table, tau = 281.0 ms",
        apply: |s| {
            s.controller.gain_table = GainTable::TauFixed(0.2810);
        },
        published: Some([0.0804, 23.9761, 1.36]),
    },
];

struct Job {
    row: usize,
    seed: u64,
}

impl Job {
    /// Every row at `seeds` seeds from `first_seed`, row by row.
    fn all(first_seed: u64, seeds: u64) -> Vec<Job> {
        (0..ROWS.len())
            .flat_map(|row| {
                (0..seeds).map(move |k| Job {
                    row,
                    seed: first_seed + k,
                })
            })
            .collect()
    }
}

/// The header of `compare.csv`.
const CSV_HEADER: &str = "set,label,seeds,j1_mean,j1_std,j2_mean,j2_std,j_mean,j_std,reached_goal_all,rtt_mean_s,j1_pub,j2_pub,j_pub,figure\n";

struct Done {
    summary: PlantSummary,
    rows: Option<Vec<TrajectoryRow>>,
    wall_s: f64,
}

/// Every job (a row at a seed) on the pool, the trajectory kept at `args`' first seed.
fn run_all(
    args: &Args,
    jobs: &[Job],
    patch: &(impl Fn(usize, u64) -> anyhow::Result<Scenario> + Sync),
) -> anyhow::Result<Vec<Done>> {
    let first_seed = args.common.seed;
    let memo = common::baseline::WeightsMemo::default();
    pool::map(
        "compare",
        jobs,
        args.common.threads(),
        args.common.quiet,
        |job| {
            let ra = resolve(patch(job.row, job.seed)?)?;
            let keep = job.seed == first_seed;
            let mut rows = Vec::new();
            let o = simulate(&ra, &memo.weights(&ra), |r| {
                if keep {
                    rows.push(*r)
                }
            })?;
            Ok(Done {
                summary: o.summary,
                rows: keep.then_some(rows),
                wall_s: o.wall_s,
            })
        },
    )
}

/// The summary's title, command line and table header.
fn md_header(args: &Args, seeds: u64, first_seed: u64, extra: &[String]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Chapter V comparison (virtual time, builtin `ispace` path, mean of {seeds} seeds from {first_seed})\n"
    );
    let _ = writeln!(
        md,
        "Command: `ispace lab compare --seeds {seeds} --seed {first_seed}{}{}`\n",
        args.loop_mode
            .map_or(String::new(), |l| format!(" --loop {l}")),
        if extra.is_empty() {
            String::new()
        } else {
            format!(" --sim-args \"{}\"", extra.join(" "))
        }
    );
    let _ = writeln!(
        md,
        "Each row's scenario (first seed) is `scenarios/run_NN_*.toml`: `ispace sim --scenario FILE` \
         replays it, `ispace run --scenario FILE` runs it over real UDP.\n\n\
         | set | run | J1 (m s) | J2 (s) | J | J std | published J1 | published J2 | published J |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    md
}

/// Where a row's four-panel figure and trajectory CSV go, and what they show.
struct Figure<'a> {
    out: &'a std::path::Path,
    path: &'a common::path::Path,
    seed: u64,
}

impl Figure<'_> {
    /// Row `r`'s figure and CSV (`name`.svg, `name`.csv) of `rows`, its first seed's run
    /// (summary `s`).
    fn write(
        &self,
        name: &str,
        r: &Row,
        rows: &[TrajectoryRow],
        s: &PlantSummary,
    ) -> anyhow::Result<()> {
        let title = format!(
            "Set {} | {} | seed {} | J1 {:.4}  J2 {:.2} s  J {:.2}",
            r.set, r.label, self.seed, s.j1, s.j2, s.j
        );
        write(
            self.out,
            &format!("{name}.svg"),
            &fig::four_panel(&title, self.path, rows, s.reached_goal.then_some(s.j2)),
        )?;
        let mut t = String::from(TrajectoryRow::CSV_HEADER);
        t.push('\n');
        for row in rows {
            t.push_str(&row.to_csv());
            t.push('\n');
        }
        write(self.out, &format!("{name}.csv"), &t)?;
        Ok(())
    }
}

/// Row `i` (`r`) of the summary's table and of the CSV, over its `runs` (`seeds` seeds);
/// `name` is its figure's; `no_extra`: no --sim-args (the baseline's J is then 1).
fn row_lines(
    (md, csv): (&mut String, &mut String),
    (i, r): (usize, &Row),
    runs: &[&Done],
    seeds: u64,
    name: &str,
    no_extra: bool,
) {
    let col = |f: fn(&PlantSummary) -> f64| {
        mean_std(&runs.iter().map(|d| f(&d.summary)).collect::<Vec<_>>())
    };
    let (j1, j1s) = col(|s| s.j1);
    let (j2, j2s) = col(|s| s.j2);
    let (j, js) = col(|s| s.j);
    let (rtt, _) = col(|s| s.rtt_mean_s);
    let all_goal = runs.iter().all(|d| d.summary.reached_goal);
    let p = r.published;
    let pf = |k: usize, prec: usize| p.map_or("-".to_string(), |v| format!("{:.*}", prec, v[k]));
    let goal = if all_goal {
        ""
    } else {
        " (goal not reached in every seed)"
    };
    // The default weights are normalised on the baseline run, so its J (ours and the
    // dissertation's) is 1 by construction, not a reproduction.
    let construction = if i == BASELINE && no_extra {
        " (J = 1 by construction: the weights are normalised on this run)"
    } else {
        ""
    };
    let _ = writeln!(
        md,
        "| {} | {}{goal}{construction} | {j1:.4} | {j2:.2} | {j:.2} | {js:.2} | {} | {} | {} |",
        r.set,
        r.label,
        pf(0, 4),
        pf(1, 4),
        pf(2, 2)
    );
    let _ = writeln!(
        csv,
        "{},\"{}\",{seeds},{j1:.6},{j1s:.6},{j2:.4},{j2s:.4},{j:.4},{js:.4},{all_goal},{rtt:.5},{},{},{},{name}.svg",
        r.set, r.label, pf(0, 4), pf(1, 4), pf(2, 2)
    );
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

fn slug(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

pub fn main(args: Args) -> anyhow::Result<()> {
    let out = args.common.out_dir("compare")?;
    let extra: Vec<String> = args
        .sim_args
        .as_deref()
        .unwrap_or("")
        .split_whitespace()
        .map(String::from)
        .collect();
    let seeds = args.seeds.max(1);
    // Every row is a patch of the default scenario: validate each before starting.
    let user = super::flags(&extra)?;
    let patch = |row: usize, seed: u64| -> anyhow::Result<Scenario> {
        let mut s = patched(&user, ROWS[row].apply)?;
        if let Some(l) = args.loop_mode {
            s.plant.loop_mode = l;
        }
        s.seed = seed;
        Ok(s)
    };
    for row in 0..ROWS.len() {
        resolve(patch(row, args.common.seed)?)?;
    }
    let jobs = Job::all(args.common.seed, seeds);
    let first_seed = args.common.seed;
    let done = run_all(&args, &jobs, &patch)?;
    // The figures draw the path the rows ran (the builtin one unless --sim-args changes it).
    let path = resolve(patch(0, first_seed)?)?.path;
    let mut csv = String::from(CSV_HEADER);
    let mut md = md_header(&args, seeds, first_seed, &extra);
    let fig = Figure {
        out: &out,
        path: &path,
        seed: first_seed,
    };
    let (mut sim_s, mut wall_s) = (0.0, 0.0);
    for (i, r) in ROWS.iter().enumerate() {
        let runs: Vec<&Done> = done
            .iter()
            .zip(&jobs)
            .filter(|(_, j)| j.row == i)
            .map(|(d, _)| d)
            .collect();
        for d in &runs {
            sim_s += d.summary.j2;
            wall_s += d.wall_s;
        }
        let name = format!("run_{:02}_{}", i + 1, slug(r.label));
        // The row's scenario at its first seed: `ispace sim --scenario` replays that run.
        write_scenario(&out, &name, &patch(i, first_seed)?)?;
        if let Some(rows) = runs.iter().find_map(|d| d.rows.as_ref()) {
            fig.write(&name, r, rows, &runs[0].summary)?;
        }
        row_lines(
            (&mut md, &mut csv),
            (i, r),
            &runs,
            seeds,
            &name,
            extra.is_empty(),
        );
    }
    let _ = writeln!(
        md,
        "\nJ = w1 J1 + w2 J2 with the weights normalised on the no-delay run of this path \
         (docs/RESULTS.md). Simulated {sim_s:.0} s of robot time in {wall_s:.2} s of loop \
         wall time: {:.0} simulated s per wall s (one thread). Figures: run_NN_*.svg.",
        sim_s / wall_s.max(1e-9)
    );
    write(&out, "compare.csv", &csv)?;
    write(&out, "summary.md", &md)?;
    super::print(&md)?;
    super::print(&format!("output: {}\n", out.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lab::scenario;
    use shell::cli::ScenarioArgs;

    /// Each row's flags of `ispace sim`, as the table's docs give them.
    const FLAGS: &[&[&str]] = &[
        &["--rtt", "none", "--middleware", "none"],
        &["--middleware", "none"],
        &["--middleware", "gsm"],
        &["--middleware", "gsm", "--fp-source", "model"],
        &["--middleware", "gsm", "--gs-look-ahead"],
        &["--middleware", "gsm+"],
        &["--middleware", "gsm", "--tracker", "vp"],
        &["--middleware", "none", "--extra-delay", "0.35"],
        &["--middleware", "gsm", "--extra-delay", "0.35"],
        &[
            "--middleware",
            "gsm",
            "--fp-source",
            "model",
            "--extra-delay",
            "0.35",
        ],
        &[
            "--middleware",
            "gsm",
            "--gs-look-ahead",
            "--extra-delay",
            "0.35",
        ],
        &["--middleware", "gsm+", "--extra-delay", "0.35"],
        &[
            "--middleware",
            "gsm",
            "--tracker",
            "vp",
            "--extra-delay",
            "0.35",
        ],
        &["--gain-table", "kappa=0.0"],
        &["--gain-table", "kappa=1.8573"],
        &["--gain-table", "kappa=11.5607"],
        &["--gain-table", "tau=0.2100"],
        &["--gain-table", "tau=0.2369"],
        &["--gain-table", "tau=0.2810"],
    ];

    #[test]
    fn each_row_is_the_scenario_its_flags_give() {
        assert_eq!(FLAGS.len(), ROWS.len());
        let none = super::super::flags(&[]).unwrap();
        for (row, flags) in ROWS.iter().zip(FLAGS) {
            let argv: Vec<String> = flags.iter().map(|s| s.to_string()).collect();
            let want = scenario(&argv).unwrap().to_toml();
            assert_eq!(
                patched(&none, row.apply).unwrap().to_toml(),
                want,
                "{}",
                row.label
            );
        }
    }

    #[test]
    fn the_users_flags_override_the_rows() {
        let user = super::super::flags(&["--middleware".into(), "fp".into()]).unwrap();
        let s = patched(&user, ROWS[2].apply).unwrap();
        assert_eq!(s.controller.middleware, MiddlewareKind::FP);
    }

    #[test]
    fn the_baseline_row_is_the_run_the_weights_are_normalised_on() {
        let r = &ROWS[BASELINE];
        assert_eq!(FLAGS[BASELINE], ["--rtt", "none", "--middleware", "none"]);
        let s = patched(&ScenarioArgs::default(), r.apply).unwrap();
        assert_eq!(s.network.rtt, RttSpec::None);
        assert_eq!(s.controller.middleware, MiddlewareKind::NONE);
        assert_eq!(r.published.map(|p| p[2]), Some(1.00));
    }
}
