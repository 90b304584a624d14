//! The look-ahead validation sweep `ispace lab tune` runs for PP and for QC: full-robot
//! runs on the `halfcircle` path with no delay, each look-ahead once without camera noise
//! and over [`SEEDS`] noisy seeds, and the cost-curve figure with the tuned value marked.
//! The runs are `ispace sim` runs ([`crate::sim::simulate`]) of a scenario built as a
//! value; the tracker's settings come from the caller.

use super::{patched, pool, resolve};
use crate::plot::{Figure, Panel, Series};
use common::baseline::WeightsMemo;
use common::rtt::RttSpec;
use common::scenario::{MiddlewareKind, Scenario};
use serde::Serialize;
use shell::cli::ScenarioArgs;

/// Camera-noise seeds averaged per look-ahead.
pub const SEEDS: u64 = 3;

/// One look-ahead of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// The look-ahead (m): PP's d0 or QC's d_max.
    pub x: f64,
    pub j1_clean: f64,
    pub j1_noise_mean: f64,
    pub reached_all: bool,
}

/// The scenario of one halfcircle run with no delay and no middleware: `tracker` (the
/// tracker's settings), sampling `period`, `seed`, camera noise on or off.
pub fn halfcircle(
    tracker: impl FnOnce(&mut Scenario),
    period: f64,
    seed: u64,
    noise: bool,
) -> anyhow::Result<Scenario> {
    patched(&ScenarioArgs::default(), |s| {
        s.path = "halfcircle".into();
        tracker(s);
        s.plant.period = period;
        s.network.rtt = RttSpec::None;
        s.controller.middleware = MiddlewareKind::NONE;
        s.seed = seed;
        s.plant.max_time = 200.0;
        if noise {
            s.plant.noise = true;
        }
    })
}

/// One run: `(J1, reached goal)`, with the weights of its path from `memo`.
pub fn run(s: Scenario, memo: &WeightsMemo) -> anyhow::Result<(f64, bool)> {
    let r = resolve(s)?;
    let o = crate::sim::simulate(&r, &memo.weights(&r), |_| {})?;
    Ok((o.summary.j1, o.summary.reached_goal))
}

/// Run the scenario `scenario_of(x, noise, seed)` for every look-ahead in `xs`: once clean
/// (seed `seed`) and with noise at seeds `seed..seed + SEEDS`, on `threads` threads. With
/// `out`, each look-ahead's clean scenario is written as `out/scenarios/<label>_<x>.toml`.
pub fn sweep(
    label: &str,
    xs: &[f64],
    seed: u64,
    (threads, quiet): (usize, bool),
    out: Option<&std::path::Path>,
    scenario_of: impl Fn(f64, bool, u64) -> anyhow::Result<Scenario> + Sync,
) -> anyhow::Result<Vec<Point>> {
    if let Some(dir) = out {
        for x in xs {
            let name = format!("{}_{x}", label.replace(' ', "_"));
            super::write_scenario(dir, &name, &scenario_of(*x, false, seed)?)?;
        }
    }
    let memo = WeightsMemo::default();
    let one = |x, noise, s| run(scenario_of(x, noise, s)?, &memo);
    let jobs: Vec<(f64, bool, u64)> = xs
        .iter()
        .flat_map(|x| {
            [(*x, false, seed)]
                .into_iter()
                .chain((0..SEEDS).map(move |k| (*x, true, seed + k)))
        })
        .collect();
    let res = pool::map(label, &jobs, threads, quiet, |(x, noise, s)| {
        one(*x, *noise, *s)
    })?;
    let n = 1 + SEEDS as usize;
    Ok(xs
        .iter()
        .zip(res.chunks(n))
        .map(|(x, c)| Point {
            x: *x,
            j1_clean: c[0].0,
            j1_noise_mean: c[1..].iter().map(|r| r.0).sum::<f64>() / SEEDS as f64,
            reached_all: c.iter().all(|r| r.1),
        })
        .collect())
}

/// The cost-curve figure (SVG): J1 over the look-ahead without and with noise, the tuned
/// value as a dashed line.
pub fn figure(
    title: &str,
    panel_title: &str,
    xlabel: &str,
    points: &[Point],
    tuned: Option<f64>,
) -> String {
    let (clean, noisy) = curves(points);
    let mut p = Panel::new(panel_title, xlabel, "J1 (m s)");
    p.y_from_zero = true;
    p.series
        .push(Series::new("no noise", "#1f5fd0", clean.clone()));
    p.series.push(Series::new(
        &format!("camera noise ({SEEDS} seeds)"),
        "#e67e22",
        noisy,
    ));
    p.series.push(Series::new("", "#1f5fd0", clean).dots());
    p.vlines.extend(tuned);
    Figure::new(title, vec![p], 1).to_svg()
}

/// The J1-optimal look-ahead of the sweep, without and with noise, as text (`-` if none).
pub fn best(points: &[Point]) -> [String; 2] {
    let (clean, noisy) = curves(points);
    let best = |v: &[[f64; 2]]| {
        v.iter()
            .min_by(|a, b| a[1].total_cmp(&b[1]))
            .map_or("-".into(), |p| format!("{:.3} m", p[0]))
    };
    [best(&clean), best(&noisy)]
}

fn curves(points: &[Point]) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    (
        points.iter().map(|p| [p.x, p.j1_clean]).collect(),
        points.iter().map(|p| [p.x, p.j1_noise_mean]).collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lab::scenario;

    fn flags(f: &[&str]) -> Scenario {
        scenario(&f.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
    }

    #[test]
    fn a_halfcircle_run_is_the_scenario_its_flags_give() {
        let qc = crate::lab::tune_qc::scenario(
            common::tracker::QcParams {
                alpha: 0.156,
                d_max: 0.61,
                d_min: 0.05,
                beta: 1.5,
            },
            true,
            7,
        )
        .unwrap();
        let want = flags(&[
            "--path",
            "halfcircle",
            "--tracker",
            "qc",
            "--alpha",
            "0.156",
            "--qc-d-max",
            "0.61",
            "--qc-d-min",
            "0.05",
            "--qc-beta",
            "1.5",
            "--period",
            "0.1",
            "--rtt",
            "none",
            "--middleware",
            "none",
            "--seed",
            "7",
            "--max-time",
            "200",
            "--noise",
        ]);
        assert_eq!(qc.to_toml(), want.to_toml());
        let pp = halfcircle(
            |s| {
                s.controller.tracker.kind = common::scenario::TrackerName::Pp;
                s.controller.tracker.pp.d0 = 0.4;
            },
            0.05,
            2,
            false,
        )
        .unwrap();
        let want = flags(&[
            "--path",
            "halfcircle",
            "--tracker",
            "pp",
            "--pp-d0",
            "0.4",
            "--period",
            "0.05",
            "--rtt",
            "none",
            "--middleware",
            "none",
            "--seed",
            "2",
            "--max-time",
            "200",
        ]);
        assert_eq!(pp.to_toml(), want.to_toml());
    }
}
