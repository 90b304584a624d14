//! `ispace lab tune`'s QC validation: the Quadratic Curve tracker on the `halfcircle` path
//! (R = 1 m) at alpha 0.126 m/s (Chapter II's QC speed) with T = 0.1 s, no delay, over a
//! range of `d_max` with `beta` and `d_min` at their AE-tuned values (fitted at
//! `s_UGV = alpha T` over the `--r-path` circles), with and without camera noise. The QC
//! look-ahead is set through `common::tracker::QcParams` in the controller configuration;
//! each run is an `ispace sim` run ([`super::lookahead`], `crate::sim::simulate`).

use super::lookahead::{self, Point};
use super::tune::Args;
use super::{parse_list, write};
use common::analysis::ae::{qc_row, DmaxBeta};
use common::analysis::ae_lag::Lag;
use common::scenario::{Scenario, TrackerName};
use common::tracker::QcParams;
use serde::Serialize;
use std::fmt::Write as _;

/// Chapter II's QC speed gain (m/s) and sampling period (s).
pub const ALPHA: f64 = 0.126;
pub const PERIOD: f64 = 0.1;

/// One look-ahead of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Row {
    pub d_max: f64,
    pub j1_clean: f64,
    pub j1_noise_mean: f64,
    pub reached_all: bool,
}

/// The AE-tuned QC look-ahead law at `s_UGV = alpha T` (with `lag`'s time constant, at T).
pub fn tuned(r_path: &[f64], eps_e: f64, lag: Option<Lag>) -> Option<DmaxBeta> {
    let s = ALPHA * PERIOD;
    let lag = lag.map(|l| Lag {
        period: PERIOD,
        ..l
    });
    qc_row(r_path, s, eps_e, lag).fit
}

/// The scenario of one full-robot run of QC with `params` on the halfcircle.
pub fn scenario(params: QcParams, noise: bool, seed: u64) -> anyhow::Result<Scenario> {
    let tracker = |s: &mut Scenario| {
        let t = &mut s.controller.tracker;
        t.kind = TrackerName::Qc;
        t.qc.alpha = params.alpha;
        t.qc.d_max = params.d_max;
        t.qc.d_min = params.d_min;
        t.qc.beta = params.beta;
    };
    lookahead::halfcircle(tracker, PERIOD, seed, noise)
}

/// QC over `d_maxes` with `beta`, `d_min` of `law` (`d_min` capped at each `d_max`), one
/// noiseless run and [`lookahead::SEEDS`] noisy ones (seeds `seed..`) per value.
pub fn sweep(
    d_maxes: &[f64],
    law: DmaxBeta,
    seed: u64,
    (threads, quiet): (usize, bool),
    out: Option<&std::path::Path>,
) -> anyhow::Result<Vec<Row>> {
    let points = lookahead::sweep(
        "qc validate",
        d_maxes,
        seed,
        (threads, quiet),
        out,
        |d, noise, s| {
            let p = QcParams {
                alpha: ALPHA,
                d_max: d,
                d_min: law.d_min.min(d),
                beta: law.beta,
            };
            scenario(p, noise, s)
        },
    )?;
    Ok(points
        .iter()
        .map(|p| Row {
            d_max: p.x,
            j1_clean: p.j1_clean,
            j1_noise_mean: p.j1_noise_mean,
            reached_all: p.reached_all,
        })
        .collect())
}

/// The QC validation: `qc_validation.{csv,json,svg}` and a paragraph of `md`.
pub fn validate(a: &Args, out: &std::path::Path, md: &mut String) -> anyhow::Result<()> {
    let r_path = parse_list("--r-path", &a.r_path)?;
    let fit = tuned(&r_path, a.eps_e, a.lag()?);
    // Without a fit (fewer than three circles qualify: the smallest sets d_min, two more
    // d_max and beta) sweep around Chapter V's law.
    let ch5 = QcParams::chapter5();
    let law = fit.unwrap_or(DmaxBeta {
        s_ugv: ALPHA * PERIOD,
        d_max: ch5.d_max,
        beta: ch5.beta,
        d_min: ch5.d_min,
        clamped: true,
    });
    let d_maxes = parse_list("--d0", &a.d0)?;
    let rows = sweep(
        &d_maxes,
        law,
        a.common.seed,
        (a.common.threads(), a.common.quiet),
        Some(out),
    )?;
    let mut csv = String::from("d_max,beta,d_min,j1_clean,j1_noise_mean,reached_all\n");
    for r in &rows {
        let _ = writeln!(
            csv,
            "{},{},{},{:.6},{:.6},{}",
            r.d_max,
            law.beta,
            law.d_min.min(r.d_max),
            r.j1_clean,
            r.j1_noise_mean,
            r.reached_all
        );
    }
    write(out, "qc_validation.csv", &csv)?;
    let j = serde_json::json!({ "tuned": fit, "law": law, "alpha": ALPHA, "period": PERIOD, "rows": rows });
    write(
        out,
        "qc_validation.json",
        &serde_json::to_string_pretty(&j)?,
    )?;
    let points: Vec<Point> = rows
        .iter()
        .map(|r| Point {
            x: r.d_max,
            j1_clean: r.j1_clean,
            j1_noise_mean: r.j1_noise_mean,
            reached_all: r.reached_all,
        })
        .collect();
    let svg = lookahead::figure(
        "AE-tuned QC d_max on the cost curve (dashed: tuned d_max)",
        &format!(
            "QC on halfcircle (R 1 m), alpha {ALPHA} m/s, T {PERIOD} s, beta {:.3}, d_min {:.3}",
            law.beta, law.d_min
        ),
        "d_max (m)",
        &points,
        fit.map(|f| f.d_max),
    );
    write(out, "qc_validation.svg", &svg)?;
    let [best_clean, best_noisy] = lookahead::best(&points);
    let _ = writeln!(
        md,
        "\nQC validation (`qc_validation.svg/.csv/.json`): QC on halfcircle, alpha {ALPHA} m/s, \
         s_UGV = {:.4} m: AE law {}; J1-optimal d_max on the sweep: {} without noise, {} with \
         camera noise.",
        ALPHA * PERIOD,
        fit.map_or(
            "none (fewer than three circles qualify; swept with Chapter V's beta, d_min)".into(),
            |f| format!(
                "d_max {:.3} m, beta {:.3}, d_min {:.3} m",
                f.d_max, f.beta, f.d_min
            )
        ),
        best_clean,
        best_noisy,
    );
    Ok(())
}
