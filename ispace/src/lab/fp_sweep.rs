//! `ispace lab fp-sweep` and `ispace lab response-time`: Chapter IV. QC with
//! alpha = 0.156 m/s on `turn90`, constant RTT, over chassis mass M and motor constant
//! K_m, with and without the FP (the `fp` and `none` middleware presets, reference-command
//! FP as in the dissertation unless `--fp-source` says otherwise); `T_UGV` (50 % step rise,
//! `common::ugv::response_time`) over M and K_m; and J1, J2 over (T_UGV, tau) as contours.

use super::{parse_list, patched, pool, resolve, write, Common};
use crate::plot::{heatmap, Grid};
use common::baseline::WeightsMemo;
use common::ugv::{response_time, UgvParams};
use shell::cli::ScenarioArgs;
use std::fmt::Write as _;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[command(flatten)]
    pub common: Common,
    /// Chassis masses (kg): list or lo:hi:n.
    #[arg(long, default_value = "1.5:15.5:5")]
    pub mass: String,
    /// Motor constants (N m/A).
    #[arg(long, default_value = "0.25e-3:2.0e-3:5")]
    pub km: String,
    /// Constant RTTs (s).
    #[arg(long, default_value = "0:0.8:5")]
    pub tau: String,
    /// FP velocity source (reference = the dissertation's FP).
    #[arg(long, default_value = "reference")]
    pub fp_source: String,
}

#[derive(clap::Args, Debug, Clone)]
pub struct RtArgs {
    #[command(flatten)]
    pub common: Common,
    #[arg(long, default_value = "1.5:15.5:8")]
    pub mass: String,
    #[arg(long, default_value = "0.25e-3:2.0e-3:8")]
    pub km: String,
    /// Chassis mass (kg) of the (T_UGV, tau) contour sweep, over --km.
    #[arg(long, default_value_t = 1.5)]
    pub contour_mass: f64,
    #[arg(long, default_value = "0:0.8:5")]
    pub tau: String,
    #[arg(long, default_value = "reference")]
    pub fp_source: String,
}

/// J1, J2, reached goal.
type Score = (f64, f64, bool);

#[derive(Clone, Copy)]
struct Job {
    m: f64,
    km: f64,
    tau: f64,
    fp: bool,
}

/// The scenario of one run of the sweep: in the stop-and-wait loop, the one command per
/// delay that Chapter IV's FP analysis assumes.
fn job_scenario(job: &Job, fp_source: &str) -> anyhow::Result<common::scenario::Scenario> {
    use common::scenario::{LoopMode, MiddlewareKind, RobotSource};
    let fp_source: common::gsm::FpSource = fp_source
        .parse()
        .map_err(|e| shell::exit::config_err(format!("--fp-source {fp_source}"), e))?;
    let robot = UgvParams::ana2()
        .with_mass(job.m)
        .with_motor_constant(job.km);
    patched(&ScenarioArgs::default(), |s| {
        s.plant.loop_mode = LoopMode::StopAndWait;
        s.path = "turn90".into();
        s.controller.tracker.qc.alpha = 0.156;
        s.network.rtt = common::rtt::RttSpec::Const(job.tau);
        s.controller.middleware = match job.fp {
            true => MiddlewareKind::FP,
            false => MiddlewareKind::NONE,
        };
        s.controller.fp_source = fp_source;
        s.plant.max_time = 300.0;
        s.robot = RobotSource::Params(robot);
    })
}

impl Job {
    /// The name of the job's scenario file.
    fn name(&self) -> String {
        format!(
            "{}_m{}_km{}_tau{}",
            if self.fp { "fp" } else { "nofp" },
            self.m,
            self.km,
            self.tau
        )
    }
}

/// A note for a summary row at delay `tau` whose runs without and with the FP gave `n`
/// and `f` (J1, J2, reached): with no delay the FP predicts over nothing, so the two are one
/// run, equal by construction.
fn same_run(tau: f64, n: (f64, f64, bool), f: (f64, f64, bool)) -> &'static str {
    if tau == 0.0 && n == f {
        " (by construction: no delay to predict over)"
    } else {
        ""
    }
}

fn run(job: &Job, fp_source: &str, memo: &WeightsMemo) -> anyhow::Result<(f64, f64, bool)> {
    let r = resolve(job_scenario(job, fp_source)?)?;
    let o = crate::sim::simulate(&r, &memo.weights(&r), |_| {})?;
    Ok((o.summary.j1, o.summary.j2, o.summary.reached_goal))
}

fn sweep(
    ms: &[f64],
    kms: &[f64],
    taus: &[f64],
    fp_source: &str,
    c: &Common,
) -> anyhow::Result<Vec<(Job, Score)>> {
    let mut jobs = Vec::new();
    for fp in [false, true] {
        for &tau in taus {
            for &km in kms {
                for &m in ms {
                    jobs.push(Job { m, km, tau, fp });
                }
            }
        }
    }
    // Every job runs turn90: its weights are computed once.
    let memo = WeightsMemo::default();
    let res = pool::map("fp-sweep", &jobs, c.threads(), c.quiet, |j| {
        run(j, fp_source, &memo)
    })?;
    Ok(jobs.into_iter().zip(res).collect())
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let out = a.common.out_dir("fp-sweep")?;
    let (ms, kms, taus) = (
        parse_list("--mass", &a.mass)?,
        parse_list("--km", &a.km)?,
        parse_list("--tau", &a.tau)?,
    );
    let res = sweep(&ms, &kms, &taus, &a.fp_source, &a.common)?;
    let mut csv = String::from("fp,mass_kg,km_nm_per_a,tau_s,j1,j2,reached_goal,scenario\n");
    for (j, r) in &res {
        // Each row's scenario: `ispace sim --scenario FILE` replays it.
        let name = j.name();
        super::write_scenario(&out, &name, &job_scenario(j, &a.fp_source)?)?;
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.6},{:.4},{},scenarios/{name}.toml",
            j.fp, j.m, j.km, j.tau, r.0, r.1, r.2
        );
    }
    write(&out, "fp_sweep.csv", &csv)?;
    let mut md = format!(
        "# FP sweep (Chapter IV): turn90, QC alpha 0.156 m/s, constant RTT\n\nCommand: `ispace lab fp-sweep --mass {} --km {} --tau {}`\n\n\
         J2 (s) at the nominal-ish corner M = {} kg, K_m = {} N m/A over tau:\n\n| tau (s) | no FP J1 | no FP J2 | FP J1 | FP J2 |\n|---|---|---|---|---|\n",
        a.mass, a.km, a.tau, ms[0], kms[kms.len() - 1]
    );
    let get = |fp: bool, m: f64, km: f64, tau: f64| {
        res.iter()
            .find(|(j, _)| j.fp == fp && j.m == m && j.km == km && j.tau == tau)
            .map(|(_, r)| *r)
    };
    for &t in &taus {
        let (n, f) = (
            get(false, ms[0], kms[kms.len() - 1], t),
            get(true, ms[0], kms[kms.len() - 1], t),
        );
        if let (Some(n), Some(f)) = (n, f) {
            let _ = writeln!(
                md,
                "| {t}{} | {:.4} | {:.2} | {:.4} | {:.2} |",
                same_run(t, n, f),
                n.0,
                n.1,
                f.0,
                f.1
            );
        }
    }
    sweep_maps(&out, &res, (&ms, &kms, &taus))?;
    let _ = writeln!(md, "\nHeat maps: `j1|j2_{{nofp,fp}}_tau<T>.svg` over (M, K_m) per tau; every run in fp_sweep.csv.");
    write(&out, "summary.md", &md)?;
    super::print(&md)?;
    super::print(&format!("output: {}\n", out.display()))?;
    Ok(())
}

pub fn response_main(a: RtArgs) -> anyhow::Result<()> {
    let out = a.common.out_dir("response-time")?;
    let (ms, kms, taus) = (
        parse_list("--mass", &a.mass)?,
        parse_list("--km", &a.km)?,
        parse_list("--tau", &a.tau)?,
    );
    let t_ugv =
        |m: f64, k: f64| response_time(&UgvParams::ana2().with_mass(m).with_motor_constant(k), 0.5);
    let cells: Vec<(f64, f64)> = kms
        .iter()
        .flat_map(|k| ms.iter().map(move |m| (*m, *k)))
        .collect();
    let t = pool::map(
        "T_UGV",
        &cells,
        a.common.threads(),
        a.common.quiet,
        |(m, k)| Ok(t_ugv(*m, *k)),
    )?;
    let mut csv = String::from("mass_kg,km_nm_per_a,t_ugv_s\n");
    for ((m, k), t) in cells.iter().zip(&t) {
        let _ = writeln!(csv, "{m},{k},{t:.6}");
    }
    write(&out, "t_ugv.csv", &csv)?;
    t_ugv_map(&out, &t, &ms, &kms)?;
    // (T_UGV, tau): sweep K_m at one mass; T_UGV falls with K_m, so sort by T_UGV.
    let m0 = a.contour_mass;
    let res = sweep(&[m0], &kms, &taus, &a.fp_source, &a.common)?;
    let mut order: Vec<(f64, f64)> = kms.iter().map(|k| (t_ugv(m0, *k), *k)).collect();
    order.sort_by(|x, y| x.0.total_cmp(&y.0));
    let find = |fp: bool, km: f64, tau: f64| {
        res.iter()
            .find(|(j, _)| j.fp == fp && j.km == km && j.tau == tau)
            .map(|(_, r)| *r)
    };
    let mut md = format!(
        "# UGV response time and the FP sweep over (T_UGV, tau)\n\nCommand: `ispace lab response-time --mass {} --km {} --contour-mass {m0} --tau {}`\n\n\
         T_UGV (s) over (M, K_m): t_ugv.csv / t_ugv.svg (range {:.3} to {:.3} s).\n\n\
         turn90, QC alpha 0.156 m/s, M = {m0} kg, K_m swept:\n\n| K_m (N m/A) | T_UGV (s) | tau (s) | J1 no FP | J2 no FP | J1 FP | J2 FP |\n|---|---|---|---|---|---|---|\n",
        a.mass,
        a.km,
        a.tau,
        t.iter().cloned().fold(f64::INFINITY, f64::min),
        t.iter().cloned().fold(0.0, f64::max),
    );
    let mut csv2 = String::from("fp,mass_kg,km_nm_per_a,t_ugv_s,tau_s,j1,j2,reached_goal\n");
    for (tu_k, km) in &order {
        for &tau in &taus {
            let (n, f) = (find(false, *km, tau), find(true, *km, tau));
            if let (Some(n), Some(f)) = (n, f) {
                let _ = writeln!(
                    md,
                    "| {km} | {tu_k:.3} | {tau}{} | {:.4} | {:.2} | {:.4} | {:.2} |",
                    same_run(tau, n, f),
                    n.0,
                    n.1,
                    f.0,
                    f.1
                );
                for (fp, r) in [(false, n), (true, f)] {
                    let _ = writeln!(
                        csv2,
                        "{fp},{m0},{km},{tu_k:.6},{tau},{:.6},{:.4},{}",
                        r.0, r.1, r.2
                    );
                }
            }
        }
    }
    write(&out, "t_ugv_tau.csv", &csv2)?;
    t_ugv_tau_maps(&out, &res, &order, &taus, m0)?;
    write(&out, "summary.md", &md)?;
    super::print(&md)?;
    super::print(&format!("output: {}\n", out.display()))?;
    Ok(())
}

/// Per tau, with and without FP, heat maps of J1 and J2 over (M, K_m):
/// `j1|j2_{nofp,fp}_tau<T>.svg`.
fn sweep_maps(
    out: &std::path::Path,
    res: &[(Job, Score)],
    (ms, kms, taus): (&[f64], &[f64], &[f64]),
) -> anyhow::Result<()> {
    let get = |fp: bool, m: f64, km: f64, tau: f64| {
        res.iter()
            .find(|(j, _)| j.fp == fp && j.m == m && j.km == km && j.tau == tau)
            .map(|(_, r)| *r)
    };
    for fp in [false, true] {
        for &t in taus {
            for (name, pick) in [("j1", 0usize), ("j2", 1)] {
                let z: Vec<Vec<f64>> = kms
                    .iter()
                    .map(|&km| {
                        ms.iter()
                            .map(|&m| {
                                get(fp, m, km, t).map_or(f64::NAN, |r| {
                                    if pick == 0 {
                                        r.0
                                    } else {
                                        r.1
                                    }
                                })
                            })
                            .collect()
                    })
                    .collect();
                let g = Grid {
                    xs: ms.to_vec(),
                    ys: kms.iter().map(|k| k * 1e3).collect(),
                    z,
                };
                let tag = if fp { "fp" } else { "nofp" };
                write(
                    out,
                    &format!("{name}_{tag}_tau{t}.svg"),
                    &heatmap(
                        &format!(
                            "{} {}, tau = {t} s",
                            name.to_uppercase(),
                            if fp { "with FP" } else { "without FP" }
                        ),
                        "chassis mass M (kg)",
                        "K_m (1e-3 N m/A)",
                        name,
                        &g,
                        4,
                    ),
                )?;
            }
        }
    }
    Ok(())
}

/// The heat map of T_UGV over (M, K_m): `t_ugv.svg`.
fn t_ugv_map(out: &std::path::Path, t: &[f64], ms: &[f64], kms: &[f64]) -> anyhow::Result<()> {
    let z: Vec<Vec<f64>> = t.chunks(ms.len()).map(|c| c.to_vec()).collect();
    let g = Grid {
        xs: ms.to_vec(),
        ys: kms.iter().map(|k| k * 1e3).collect(),
        z,
    };
    write(
        out,
        "t_ugv.svg",
        &heatmap(
            "UGV response time T_UGV (50 % of a wheel-speed step)",
            "chassis mass M (kg)",
            "K_m (1e-3 N m/A)",
            "T_UGV (s)",
            &g,
            6,
        ),
    )?;
    Ok(())
}

/// With and without FP, heat maps of J1 and J2 over (T_UGV, tau) at mass `m0`, K_m in
/// `order` (T_UGV, K_m), T_UGV increasing: `j1|j2_{nofp,fp}_tugv_tau.svg`.
fn t_ugv_tau_maps(
    out: &std::path::Path,
    res: &[(Job, Score)],
    order: &[(f64, f64)],
    taus: &[f64],
    m0: f64,
) -> anyhow::Result<()> {
    let tu: Vec<f64> = order.iter().map(|o| o.0).collect();
    let find = |fp: bool, km: f64, tau: f64| {
        res.iter()
            .find(|(j, _)| j.fp == fp && j.km == km && j.tau == tau)
            .map(|(_, r)| *r)
    };
    for fp in [false, true] {
        for (name, pick) in [("j1", 0usize), ("j2", 1)] {
            let z: Vec<Vec<f64>> = taus
                .iter()
                .map(|&tau| {
                    order
                        .iter()
                        .map(|(_, km)| {
                            find(fp, *km, tau)
                                .map_or(f64::NAN, |r| if pick == 0 { r.0 } else { r.1 })
                        })
                        .collect()
                })
                .collect();
            let g = Grid {
                xs: tu.clone(),
                ys: taus.to_vec(),
                z,
            };
            let tag = if fp { "fp" } else { "nofp" };
            write(
                out,
                &format!("{name}_{tag}_tugv_tau.svg"),
                &heatmap(
                    &format!(
                        "{} {} over (T_UGV, tau), M {m0} kg",
                        name.to_uppercase(),
                        if fp { "with FP" } else { "without FP" }
                    ),
                    "T_UGV (s)",
                    "tau (s)",
                    name,
                    &g,
                    6,
                ),
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_run_is_the_scenario_its_flags_give() {
        let job = Job {
            m: 3.5,
            km: 0.02,
            tau: 0.25,
            fp: true,
        };
        let got = job_scenario(&job, "model").unwrap();
        let flags: Vec<String> = [
            "--loop",
            "stop-and-wait",
            "--path",
            "turn90",
            "--alpha",
            "0.156",
            "--rtt",
            "const:0.25",
            "--middleware",
            "fp",
            "--fp-source",
            "model",
            "--max-time",
            "300",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let mut want = super::super::scenario(&flags).unwrap();
        want.robot = common::scenario::RobotSource::Params(
            UgvParams::ana2().with_mass(3.5).with_motor_constant(0.02),
        );
        assert_eq!(got.to_toml(), want.to_toml());
        assert!(job_scenario(&job, "bogus").is_err());
    }
}
