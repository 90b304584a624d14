//! `ispace lab sensitivity`: Chapter III (`docs/EXPERIMENTS.md`). The analytic one-period
//! cost J and its sensitivities at a point (`--json` for an object), the published grid as
//! tables and heat maps (`--grid`), and beside them an empirical sensitivity from the
//! simulator (`--empirical`).
//!
//! Empirical sensitivity: the same one-period scenario measured with the full UGV model
//! (`common::analysis::sensitivity::simulated_cost`: the robot, settled at `v` going
//! straight, meets a left arc of curvature `kappa` tangentially and holds its straight
//! command for one RTT `tau`; the swept area is `sum D ds` against the exact path
//! distance), differentiated by 1 % central differences. The grid CSV carries the
//! simulated J beside the closed form at every point.

use super::{pool, write, Common};
use crate::out::outln;
use crate::plot::{heatmap, Grid};
use common::analysis::sensitivity::{sensitivity, simulated_cost, Sensitivity};
use std::fmt::Write as _;
use std::path::Path as FsPath;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[command(flatten)]
    pub common: Common,
    #[arg(long, default_value_t = 0.2)]
    pub v: f64,
    #[arg(long, default_value_t = 0.3)]
    pub tau: f64,
    #[arg(long, default_value_t = 3.0)]
    pub kappa: f64,
    /// Allowed cost change dJ (m^2).
    #[arg(long, default_value_t = 1e-4)]
    pub dj: f64,
    /// Print the point as a JSON object (j, s_tau, s_kappa, s_v, d_tau, d_kappa, d_v).
    #[arg(long)]
    pub json: bool,
    /// Tables over v in {0.1,0.2,0.3}, tau in {0.1..0.5}, kappa in {1..5}, with heat maps.
    #[arg(long)]
    pub grid: bool,
    /// Also the empirical sensitivity from the simulator at the point.
    #[arg(long)]
    pub empirical: bool,
}

fn check(name: &str, v: f64) -> anyhow::Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(shell::exit::config_err(name, format!("{v} must be > 0")))
    }
}

fn print_point(s: &Sensitivity, label: &str) -> std::io::Result<()> {
    outln!("{label}")?;
    outln!("  J        {:.6e} m^2", s.j)?;
    outln!(
        "  S_tau    {:.6e} m^2/s      d_tau   {:.6e} s",
        s.s_tau,
        s.d_tau
    )?;
    outln!(
        "  S_kappa  {:.6e} m^3        d_kappa {:.6e} 1/m",
        s.s_kappa,
        s.d_kappa
    )?;
    outln!(
        "  S_v      {:.6e} m s        d_v     {:.6e} m/s",
        s.s_v,
        s.d_v
    )
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let (v, tau, kappa) = (
        check("--v", a.v)?,
        check("--tau", a.tau)?,
        check("--kappa", a.kappa)?,
    );
    let dj = check("--dj", a.dj)?;
    let s = sensitivity(v, tau, kappa, dj);
    if a.json && !a.grid && !a.empirical {
        outln!("{}", serde_json::to_string(&s)?)?;
        return Ok(());
    }
    let out = a.common.out_dir("sensitivity")?;
    let mut md = format!("# Sensitivity (Chapter III), dJ = {dj:e}\n\n");
    if a.json {
        outln!("{}", serde_json::to_string(&s)?)?;
    } else {
        print_point(
            &s,
            &format!("analytic, v {v} m/s, tau {tau} s, kappa {kappa} 1/m, dJ {dj:e}"),
        )?;
    }
    let _ = writeln!(
        md,
        "Point v {v}, tau {tau}, kappa {kappa}: `{}`\n",
        serde_json::to_string(&s)?
    );
    if a.empirical {
        empirical(&mut md, &a, (v, tau, kappa), dj)?;
    }
    if a.grid {
        grid(&mut md, &out, &a, dj)?;
    }
    write(&out, "summary.md", &md)?;
    Ok(())
}

/// The sensitivities from the full UGV model at the point (one delayed period, sum D ds;
/// 1 % central differences), printed and added to `md`.
fn empirical(
    md: &mut String,
    a: &Args,
    (v, tau, kappa): (f64, f64, f64),
    dj: f64,
) -> anyhow::Result<()> {
    let h = 0.01;
    let pts: Vec<(f64, f64, f64)> = vec![
        (v, tau, kappa),
        (v, tau * (1.0 + h), kappa),
        (v, tau * (1.0 - h), kappa),
        (v, tau, kappa * (1.0 + h)),
        (v, tau, kappa * (1.0 - h)),
        (v * (1.0 + h), tau, kappa),
        (v * (1.0 - h), tau, kappa),
    ];
    let robot = common::ugv::UgvParams::ana2();
    let c = pool::map("empirical", &pts, a.common.threads(), a.common.quiet, |p| {
        Ok(simulated_cost(&robot, p.0, p.1, p.2))
    })?;
    let e_tau = (c[1] - c[2]) / (2.0 * h * tau);
    let e_kappa = (c[3] - c[4]) / (2.0 * h * kappa);
    let e_v = (c[5] - c[6]) / (2.0 * h * v);
    let text = format!(
        "empirical (full UGV model, one delayed period, sum D ds; 1 % central differences):\n  \
         A        {:.6e} m^2\n  S_tau    {e_tau:.6e}   d_tau   {:.6e}\n  S_kappa  {e_kappa:.6e}   d_kappa {:.6e}\n  S_v      {e_v:.6e}   d_v     {:.6e}\n",
        c[0], dj / e_tau, dj / e_kappa, dj / e_v
    );
    if !a.json {
        crate::out::print(&text)?;
    }
    let _ = writeln!(md, "```\n{text}```\n");
    Ok(())
}

/// The grid's speeds (m/s), delays (s) and curvatures (1/m).
const GRID_V: [f64; 3] = [0.1, 0.2, 0.3];
const GRID_TAU: [f64; 5] = [0.1, 0.2, 0.3, 0.4, 0.5];
const GRID_KAPPA: [f64; 5] = [1.0, 2.0, 3.0, 4.0, 5.0];

/// Every grid point into `sensitivity_grid.csv` (with the simulated cost), and per speed
/// the tables and heat maps of [`grid_tables`].
fn grid(md: &mut String, out: &FsPath, a: &Args, dj: f64) -> anyhow::Result<()> {
    let robot = common::ugv::UgvParams::ana2();
    let mut csv = String::from("v,tau,kappa,j,s_tau,s_kappa,s_v,d_tau,d_kappa,d_v,j_simulated\n");
    for &v in &GRID_V {
        for &t in &GRID_TAU {
            for &k in &GRID_KAPPA {
                let s = sensitivity(v, t, k, dj);
                let _ = writeln!(
                    csv,
                    "{v},{t},{k},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
                    s.j,
                    s.s_tau,
                    s.s_kappa,
                    s.s_v,
                    s.d_tau,
                    s.d_kappa,
                    s.d_v,
                    simulated_cost(&robot, v, t, k)
                );
            }
        }
        grid_tables(md, out, v, dj)?;
    }
    write(out, "sensitivity_grid.csv", &csv)?;
    if !a.json {
        outln!("grid tables: {}", out.join("summary.md").display())?;
    }
    Ok(())
}

/// At speed `v`: d_tau, d_kappa, d_v and J over tau x kappa, each a table in `md` and a
/// heat map `NAME_vV.svg`.
fn grid_tables(md: &mut String, out: &FsPath, v: f64, dj: f64) -> anyhow::Result<()> {
    type Pick = fn(&Sensitivity) -> f64;
    let qs: [(&str, Pick); 4] = [
        ("d_tau", |s| s.d_tau),
        ("d_kappa", |s| s.d_kappa),
        ("d_v", |s| s.d_v),
        ("j", |s| s.j),
    ];
    for (name, f) in qs {
        let _ = writeln!(
            md,
            "## {name}, v = {v} m/s (rows tau s, columns kappa 1/m)\n"
        );
        let _ = writeln!(
            md,
            "| tau \\ kappa | {} |",
            GRID_KAPPA.map(|k| k.to_string()).join(" | ")
        );
        let _ = writeln!(md, "|---|{}", "---|".repeat(GRID_KAPPA.len()));
        let mut z = Vec::new();
        for &t in &GRID_TAU {
            let row: Vec<f64> = GRID_KAPPA
                .iter()
                .map(|&k| f(&sensitivity(v, t, k, dj)))
                .collect();
            let _ = writeln!(
                md,
                "| {t} | {} |",
                row.iter()
                    .map(|x| format!("{x:.4e}"))
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
            z.push(row);
        }
        md.push('\n');
        let g = Grid {
            xs: GRID_KAPPA.to_vec(),
            ys: GRID_TAU.to_vec(),
            z,
        };
        write(
            out,
            &format!("{name}_v{v}.svg"),
            &heatmap(
                &format!("{name} at v = {v} m/s, dJ = {dj:e}"),
                "kappa (1/m)",
                "tau (s)",
                name,
                &g,
                4,
            ),
        )?;
    }
    Ok(())
}
