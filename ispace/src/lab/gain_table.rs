//! `ispace lab gain-table`: the GS law `K_new(kappa, tau)` (`docs/GSM.md`) as the 2-D
//! table the controller interpolates, beside exact bisection, and the 1-D variants (kappa
//! fixed at 0, 1.8573, 11.5607; tau fixed at 0.2100, 0.2369, 0.2810 s): CSV and SVG.

use super::{parse_list, write, Common};
use crate::plot::{heatmap, Figure, Grid, Panel, Series};
use common::gsm::{k_new_bisection, GainSchedule, GainTable, DEFAULT_EPSILON, DEFAULT_K_MAX};
use std::fmt::Write as _;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[command(flatten)]
    pub common: Common,
    /// GS tolerance epsilon (m).
    #[arg(long, default_value_t = DEFAULT_EPSILON)]
    pub epsilon: f64,
    /// Curvatures (1/m): list or lo:hi:n.
    #[arg(long, default_value = "0:12:49")]
    pub kappa: String,
    /// Delays (s): list or lo:hi:n.
    #[arg(long, default_value = "0:0.8:41")]
    pub tau: String,
}

const COLORS: [&str; 3] = ["#1f5fd0", "#e67e22", "#27ae60"];

pub fn main(a: Args) -> anyhow::Result<()> {
    let out = a.common.out_dir("gain-table")?;
    let kappas = parse_list("--kappa", &a.kappa)?;
    let taus = parse_list("--tau", &a.tau)?;
    let eps = a.epsilon;
    if !(eps.is_finite() && eps > 0.0) {
        return Err(shell::exit::config_err(
            "--epsilon",
            format!("{eps} must be > 0"),
        ));
    }
    let worst = two_d(&out, &kappas, &taus, eps)?;
    one_d(&out, &kappas, &taus, eps)?;
    let md = format!(
        "# Gain tables\n\nCommand: `ispace lab gain-table --epsilon {eps} --kappa {} --tau {}`\n\n\
         * `k_new_2d.csv` / `.svg`: the 2-D table the controller interpolates, beside exact \
         bisection; largest difference on this grid {worst:.2e} m/s.\n\
         * `k_new_1d.csv` / `.svg`: kappa fixed (0, 1.8573, 11.5607) over tau; tau fixed \
         (0.2100, 0.2369, 0.2810 s) over kappa.\n",
        a.kappa, a.tau
    );
    write(&out, "summary.md", &md)?;
    super::print(&md)?;
    super::print(&format!("output: {}\n", out.display()))?;
    Ok(())
}

/// The 2-D table over `kappas` x `taus` beside exact bisection: `k_new_2d.csv` and the
/// heat map `k_new_2d.svg`. Returns the largest difference (m/s).
fn two_d(out: &std::path::Path, kappas: &[f64], taus: &[f64], eps: f64) -> anyhow::Result<f64> {
    let table = GainSchedule::new(&GainTable::TwoD, eps, DEFAULT_K_MAX);
    let mut csv = String::from("kappa,tau,k_new_table,k_new_bisection\n");
    let mut z = Vec::new();
    let mut worst: f64 = 0.0;
    for &t in taus {
        let mut row = Vec::new();
        for &k in kappas {
            let kt = table.k_new(k, t);
            let kb = k_new_bisection(k, t, eps, DEFAULT_K_MAX);
            worst = worst.max((kt - kb).abs());
            let _ = writeln!(csv, "{k},{t},{kt:.9},{kb:.9}");
            row.push(kt);
        }
        z.push(row);
    }
    write(out, "k_new_2d.csv", &csv)?;
    let g = Grid {
        xs: kappas.to_vec(),
        ys: taus.to_vec(),
        z,
    };
    write(
        out,
        "k_new_2d.svg",
        &heatmap(
            &format!("K_new(kappa, tau), 2-D table, epsilon {eps} m"),
            "kappa (1/m)",
            "tau (s)",
            "K_new (m/s)",
            &g,
            6,
        ),
    )?;
    Ok(worst)
}

/// The 1-D tables (kappa fixed over tau, tau fixed over kappa): `k_new_1d.csv` and
/// `k_new_1d.svg`.
fn one_d(out: &std::path::Path, kappas: &[f64], taus: &[f64], eps: f64) -> anyhow::Result<()> {
    let mut csv1 = String::from("variant,fixed,x,k_new\n");
    let mut p1 = Panel::new("kappa fixed: K_new over tau", "tau (s)", "K_new (m/s)");
    p1.y_from_zero = true;
    for (i, kf) in [0.0, 1.8573, 11.5607].into_iter().enumerate() {
        let s = GainSchedule::new(&GainTable::KappaFixed(kf), eps, DEFAULT_K_MAX);
        let pts: Vec<[f64; 2]> = taus.iter().map(|&t| [t, s.k_new(0.0, t)]).collect();
        for p in &pts {
            let _ = writeln!(csv1, "kappa,{kf},{},{:.9}", p[0], p[1]);
        }
        p1.series
            .push(Series::new(&format!("kappa={kf}"), COLORS[i], pts));
    }
    let mut p2 = Panel::new("tau fixed: K_new over kappa", "kappa (1/m)", "K_new (m/s)");
    p2.y_from_zero = true;
    for (i, tf) in [0.2100, 0.2369, 0.2810].into_iter().enumerate() {
        let s = GainSchedule::new(&GainTable::TauFixed(tf), eps, DEFAULT_K_MAX);
        let pts: Vec<[f64; 2]> = kappas.iter().map(|&k| [k, s.k_new(k, 0.0)]).collect();
        for p in &pts {
            let _ = writeln!(csv1, "tau,{tf},{},{:.9}", p[0], p[1]);
        }
        p2.series
            .push(Series::new(&format!("tau={tf}"), COLORS[i], pts));
    }
    write(out, "k_new_1d.csv", &csv1)?;
    write(
        out,
        "k_new_1d.svg",
        &Figure::new(
            &format!("1-D gain tables, epsilon {eps} m"),
            vec![p1, p2],
            2,
        )
        .to_svg(),
    )?;
    Ok(())
}
