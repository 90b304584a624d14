//! `ispace lab tune`: Chapter II's Accumulated-Effect look-ahead tuning
//! (`common::analysis::ae`) for QC and PP: the `d0*` table over `R_path` and `s_UGV`, the
//! QC `d_max, beta` fit with `d_min`; then a validation in the full simulator: Pure Pursuit
//! on the `halfcircle` path (R = 1 m) at 0.09 m/s with T = 0.1 s (Chapter II's setting),
//! no delay, over a range of look-aheads, with and without camera noise, with the tuned
//! `d0*` for that circle and step marked on the cost curve; and QC on the same path at
//! alpha 0.126 m/s over `d_max` (beta, d_min at their tuned values), marked the same way
//! ([`super::tune_qc`]). `--algorithm vp` validates VP the same way as PP (its own sweep
//! only).
//!
//! By default the AE map includes the robot's first-order speed lag
//! (`common::analysis::ae_lag`; time constant measured on the UGV model, sampling period
//! `--period`); `--no-lag` gives the ideal map. The summary shows the table both ways.

use super::lookahead;
use super::{parse_list, pool, write, Common};
use crate::out::outln;
use common::analysis::ae::{best_d0_lag, qc_row, Algorithm, DmaxBeta};
use common::analysis::ae_lag::Lag;
use serde_json::{json, Value};
use std::fmt::Write as _;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[command(flatten)]
    pub common: Common,
    /// qc, pp or vp.
    #[arg(long, default_value = "qc")]
    pub algorithm: String,
    /// Vector Pursuit gain k (> 1) of the VP table and validation.
    #[arg(long, default_value_t = common::tracker::VpParams::DEFAULT_K)]
    pub vp_k: f64,
    /// Path radii (m).
    #[arg(long, default_value = "0.15,0.60,1.20,1.80")]
    pub r_path: String,
    /// Distance per sampling period (m).
    #[arg(long, default_value = "0.01,0.05,0.10,0.15,0.20,0.25,0.30")]
    pub s_ugv: String,
    /// Allowed steady-state error epsilon_e (m).
    #[arg(long, default_value_t = 0.05)]
    pub eps_e: f64,
    /// Print the table as JSON (no validation runs). `d0` (and `d0_ideal`) are indexed
    /// [r_path][s_ugv]: one row per path radius, one column per step, null where no
    /// look-ahead qualifies; for QC, `dmax_beta` has one fit per step.
    #[arg(long)]
    pub json: bool,
    /// Skip the simulator validation.
    #[arg(long)]
    pub no_validate: bool,
    /// Look-aheads (m) of the validation sweep (PP: d0; QC: d_max).
    #[arg(long, default_value = "0.04:0.60:15")]
    pub d0: String,
    /// Ideal map: the robot moves exactly s_UGV per period (no speed lag).
    #[arg(long)]
    pub no_lag: bool,
    /// Sampling period T (s) of the lagged map (s_UGV = v T).
    #[arg(long, default_value_t = 0.1)]
    pub period: f64,
    /// First-order speed time constant (s) of the lagged map (default: the 63.2 % step
    /// response time of the UGV model, about 0.2756 s).
    #[arg(long)]
    pub tau_lag: Option<f64>,
}

impl Args {
    /// The lag of the map, `None` with `--no-lag`.
    pub fn lag(&self) -> anyhow::Result<Option<Lag>> {
        if self.no_lag {
            return Ok(None);
        }
        let tau = self
            .tau_lag
            .unwrap_or_else(|| common::ugv::response_time(&common::ugv::UgvParams::ana2(), 0.632));
        if !(self.period > 0.0 && self.period.is_finite() && tau >= 0.0 && tau.is_finite()) {
            return Err(shell::exit::config_err(
                "--period/--tau-lag",
                "period must be > 0 and tau >= 0",
            ));
        }
        Ok(Some(Lag {
            period: self.period,
            tau,
        }))
    }
}

pub struct Table {
    pub r_path: Vec<f64>,
    pub s_ugv: Vec<f64>,
    pub d0: Vec<Vec<Option<f64>>>,
    pub fits: Vec<DmaxBeta>,
}

pub fn table(
    alg: Algorithm,
    r_path: &[f64],
    s_ugv: &[f64],
    eps_e: f64,
    lag: Option<Lag>,
    c: &Common,
) -> anyhow::Result<Table> {
    if alg.is_qc() {
        // QC: one column per step and its fit.
        let rows = pool::map("ae table", s_ugv, c.threads(), true, |s| {
            Ok(qc_row(r_path, *s, eps_e, lag))
        })?;
        let d0 = (0..r_path.len())
            .map(|i| rows.iter().map(|row| row.d0[i]).collect())
            .collect();
        return Ok(Table {
            r_path: r_path.to_vec(),
            s_ugv: s_ugv.to_vec(),
            d0,
            fits: rows.iter().filter_map(|row| row.fit).collect(),
        });
    }
    let cells: Vec<(f64, f64)> = r_path
        .iter()
        .flat_map(|r| s_ugv.iter().map(move |s| (*r, *s)))
        .collect();
    let best = pool::map(
        "ae table",
        &cells,
        c.threads(),
        true, // a fraction of a second: no bar
        |(r, s)| Ok(best_d0_lag(alg, *r, *s, eps_e, lag).map(|t| t.d0)),
    )?;
    let d0: Vec<Vec<Option<f64>>> = best.chunks(s_ugv.len()).map(|c| c.to_vec()).collect();
    let fits = Vec::new();
    Ok(Table {
        r_path: r_path.to_vec(),
        s_ugv: s_ugv.to_vec(),
        d0,
        fits,
    })
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let alg = algorithm(&a)?;
    let r_path = parse_list("--r-path", &a.r_path)?;
    let s_ugv = parse_list("--s-ugv", &a.s_ugv)?;
    if r_path.iter().chain(&s_ugv).any(|v| *v <= 0.0) || a.eps_e <= 0.0 {
        return Err(shell::exit::config_err(
            "--r-path/--s-ugv/--eps-e",
            "values must be > 0",
        ));
    }
    let lag = a.lag()?;
    let t = table(alg, &r_path, &s_ugv, a.eps_e, lag, &a.common)?;
    let ideal = match lag {
        Some(_) => Some(table(alg, &r_path, &s_ugv, a.eps_e, None, &a.common)?),
        None => None,
    };
    let j = table_json(&a, alg, lag, &t, ideal.as_ref())?;
    if a.json {
        outln!("{}", serde_json::to_string(&j)?)?;
        return Ok(());
    }
    let out = a.common.out_dir(&format!("tune-{}", a.algorithm))?;
    write(&out, "d0_table.json", &serde_json::to_string_pretty(&j)?)?;
    let vp_k = match alg {
        Algorithm::Vp { k } => format!(" --vp-k {k}"),
        _ => String::new(),
    };
    let mut md = format!(
        "# AE tuning, {} (epsilon_e {} m)\n\nCommand: `ispace lab tune --algorithm {}{vp_k}{}`\n",
        a.algorithm.to_uppercase(),
        a.eps_e,
        a.algorithm,
        if lag.is_none() { " --no-lag" } else { "" },
    );
    let mut csv = String::from("r_path,s_ugv,d0_star,lagged\n");
    let lag_title = match lag {
        // The default tau is the 63.2 % time the model's PI gains are calibrated to.
        Some(l) if a.tau_lag.is_none() => format!(
            "with the speed lag (T {} s, tau {:.4} s, by construction: the UGV model's PI is \
             calibrated to it)",
            l.period, l.tau
        ),
        Some(l) => format!("with the speed lag (T {} s, tau {:.4} s)", l.period, l.tau),
        None => "ideal map (no speed lag)".into(),
    };
    table_md(&mut md, &mut csv, &t, &lag_title, lag.is_some());
    if let Some(i) = &ideal {
        table_md(&mut md, &mut csv, i, "ideal map (no speed lag)", false);
    }
    write(&out, "d0_table.csv", &csv)?;
    if alg.is_qc() {
        let _ = writeln!(
            md,
            "\n(Chapter V's QC uses d_max 0.2473, beta 0.7509, d_min 0.0771.)"
        );
    }
    if !a.no_validate {
        validate(&a, alg, &out, &mut md)?;
    }
    write(&out, "summary.md", &md)?;
    super::print(&md)?;
    super::print(&format!("output: {}\n", out.display()))?;
    Ok(())
}

/// `--algorithm` (and `--vp-k`) as an [`Algorithm`].
fn algorithm(a: &Args) -> anyhow::Result<Algorithm> {
    Ok(match a.algorithm.as_str() {
        "qc" => Algorithm::Qc,
        "pp" => Algorithm::Pp,
        "vp" if a.vp_k > 1.0 => Algorithm::Vp { k: a.vp_k },
        "vp" => {
            return Err(shell::exit::config_err(
                "--vp-k",
                format!("{} must be > 1 (inf gives Pure Pursuit)", a.vp_k),
            ))
        }
        o => {
            return Err(shell::exit::config_err(
                "--algorithm",
                format!("`{o}` (expected qc, pp or vp)"),
            ))
        }
    })
}

/// The tables as the JSON of `--json` and `d0_table.json`.
fn table_json(
    a: &Args,
    alg: Algorithm,
    lag: Option<Lag>,
    t: &Table,
    ideal: Option<&Table>,
) -> anyhow::Result<Value> {
    let mut j = json!({
        "algorithm": a.algorithm,
        "r_path": t.r_path,
        "s_ugv": t.s_ugv,
        "d0": t.d0,
        "lag": lag,
    });
    if let Algorithm::Vp { k } = alg {
        j["vp_k"] = json!(k);
    }
    if alg.is_qc() {
        j["dmax_beta"] = serde_json::to_value(&t.fits)?;
    }
    if let Some(i) = ideal {
        j["d0_ideal"] = serde_json::to_value(&i.d0)?;
        if alg.is_qc() {
            j["dmax_beta_ideal"] = serde_json::to_value(&i.fits)?;
        }
    }
    Ok(j)
}

/// One `d0*` table (and its QC fit) as markdown and CSV rows.
fn table_md(md: &mut String, csv: &mut String, t: &Table, title: &str, lagged: bool) {
    let _ = writeln!(
        md,
        "\nd0* (m), {title}, by R_path (rows) and s_UGV (columns); `-` where no d0 qualifies.\n\n| R_path \\ s_UGV | {} |\n|---|{}",
        t.s_ugv.iter().map(|s| format!("{s}")).collect::<Vec<_>>().join(" | "),
        "---|".repeat(t.s_ugv.len())
    );
    for (i, r) in t.r_path.iter().enumerate() {
        let cells: Vec<String> = t.d0[i]
            .iter()
            .map(|d| d.map_or("-".into(), |d| format!("{d:.4}")))
            .collect();
        let _ = writeln!(md, "| {r} | {} |", cells.join(" | "));
        for (jx, s) in t.s_ugv.iter().enumerate() {
            let _ = writeln!(
                csv,
                "{r},{s},{},{lagged}",
                t.d0[i][jx].map_or(String::new(), |d| d.to_string())
            );
        }
    }
    if !t.fits.is_empty() {
        let _ = writeln!(md, "\nQC fit `d0 = max(d_min, d_max / (1 + beta |A|))`, `A = 1/(2 R_path)`, {title} (d_min: the smallest circle's d0*; d_max, beta: the other circles; clamped: the fitted law is at most d_min on the smallest circle):\n\n| s_UGV | d_max | beta | d_min | clamped |\n|---|---|---|---|---|");
        for f in &t.fits {
            let _ = writeln!(
                md,
                "| {} | {:.4} | {:.4} | {:.4} | {} |",
                f.s_ugv,
                f.d_max,
                f.beta,
                f.d_min,
                if f.clamped { "yes" } else { "no" }
            );
        }
    }
}

/// PP on the halfcircle over look-aheads, with and without noise; then QC. VP: its own
/// sweep only.
fn validate(
    a: &Args,
    alg: Algorithm,
    out: &std::path::Path,
    md: &mut String,
) -> anyhow::Result<()> {
    if let Algorithm::Vp { .. } = alg {
        return validate_fixed(a, alg, out, md);
    }
    validate_fixed(a, Algorithm::Pp, out, md)?;
    super::tune_qc::validate(a, out, md)
}

/// A fixed-look-ahead tracker (PP or VP) on the halfcircle over `--d0`.
fn validate_fixed(
    a: &Args,
    alg: Algorithm,
    out: &std::path::Path,
    md: &mut String,
) -> anyhow::Result<()> {
    let (speed, period, radius) = (0.09, 0.1, common::path::HALFCIRCLE_RADIUS);
    let tuned = {
        let lag = a.lag()?.map(|l| Lag { period, ..l });
        best_d0_lag(alg, radius, speed * period, a.eps_e, lag).map(|t| t.d0)
    };
    let (name, tracker) = match alg {
        Algorithm::Vp { k } => (format!("VP (k {k})"), "vp"),
        _ => ("PP".to_string(), "pp"),
    };
    let d0s = parse_list("--d0", &a.d0)?;
    let tracker = |d0: f64| {
        move |s: &mut common::scenario::Scenario| {
            let t = &mut s.controller.tracker;
            if tracker == "vp" {
                t.kind = common::scenario::TrackerName::Vp;
                (t.vp.d0, t.vp.speed) = (d0, speed);
            } else {
                t.kind = common::scenario::TrackerName::Pp;
                (t.pp.d0, t.pp.speed) = (d0, speed);
            }
            t.vp.k = a.vp_k;
        }
    };
    let points = lookahead::sweep(
        "validate",
        &d0s,
        a.common.seed,
        (a.common.threads(), a.common.quiet),
        Some(out),
        |d0, noise, seed| lookahead::halfcircle(tracker(d0), period, seed, noise),
    )?;
    let mut csv = String::from("d0,j1_clean,j1_noise_mean,reached_all\n");
    for p in &points {
        let _ = writeln!(
            csv,
            "{},{:.6},{:.6},{}",
            p.x, p.j1_clean, p.j1_noise_mean, p.reached_all
        );
    }
    write(out, "validation.csv", &csv)?;
    let svg = lookahead::figure(
        "AE-tuned look-ahead on the cost curve (dashed: d0*)",
        &format!("{name} on halfcircle (R 1 m), 0.09 m/s, T 0.1 s, no delay"),
        "look-ahead d0 (m)",
        &points,
        tuned,
    );
    write(out, "validation.svg", &svg)?;
    let [best_clean, best_noisy] = lookahead::best(&points);
    let _ = writeln!(
        md,
        "\nValidation (full simulator, `validation.svg`/`.csv`): {name} on halfcircle, s_UGV = {:.3} m: \
         AE d0* = {}; J1-optimal d0 on the sweep: {} without noise, {} with camera noise.",
        speed * period,
        tuned.map_or("none".into(), |d| format!("{d:.3} m")),
        best_clean,
        best_noisy,
    );
    Ok(())
}
