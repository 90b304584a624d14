//! `ispace lab` subcommands as a user runs them (the real binary), on small grids, each
//! checked for a real property of its output.

use ispace_integration::{bin, scratch};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn lab(args: &[&str], out: &Path) -> String {
    let o = Command::new(bin("ispace"))
        .arg("lab")
        .args(args)
        .arg("--quiet")
        .arg("--out")
        .arg(out)
        .env_remove("CARGO")
        .output()
        .expect("running ispace lab");
    assert!(
        o.status.success(),
        "ispace lab {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

fn csv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(split_csv)
        .collect()
}

/// Split one CSV line, honouring double quotes.
fn split_csv(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

#[test]
fn sensitivity_json_matches_the_closed_form() {
    let out = lab(
        &[
            "sensitivity",
            "--v",
            "0.2",
            "--tau",
            "0.3",
            "--kappa",
            "3",
            "--dj",
            "1e-4",
            "--json",
        ],
        &scratch("lab_sens"),
    );
    let v: Value = serde_json::from_str(out.trim()).unwrap();
    let (vv, t, k, dj) = (0.2f64, 0.3f64, 3.0f64, 1e-4);
    let u = vv * t * k;
    let q = 1.0 / (1.0 + u * u);
    let want = [
        ("j", 0.5 * vv * t / k - 0.5 * u.atan() / (k * k)),
        ("s_tau", 0.5 * (vv / k) * (1.0 - q)),
        (
            "s_kappa",
            -0.5 * (vv * t / (k * k)) * (1.0 + q) + u.atan() / k.powi(3),
        ),
        ("s_v", 0.5 * (t / k) * (1.0 - q)),
    ];
    for (key, w) in want {
        let got = v[key].as_f64().unwrap();
        assert!((got - w).abs() <= 1e-12 * w.abs(), "{key}: {got} vs {w}");
        if let Some(name) = key.strip_prefix("s_") {
            let d = v[format!("d_{name}").as_str()].as_f64().unwrap();
            assert!((d * w - dj).abs() < 1e-15, "d for {key}");
        }
    }
}

#[test]
fn sensitivity_grid_covers_the_published_grid_and_the_simulation_agrees_at_small_u() {
    let dir = scratch("lab_sens_grid");
    lab(&["sensitivity", "--grid"], &dir);
    let rows = csv(&dir.join("sensitivity_grid.csv"));
    assert_eq!(rows.len(), 3 * 5 * 5);
    for r in &rows {
        let (j, sim): (f64, f64) = (r[3].parse().unwrap(), r[10].parse().unwrap());
        let u: f64 = r[0].parse::<f64>().unwrap()
            * r[1].parse::<f64>().unwrap()
            * r[2].parse::<f64>().unwrap();
        if u < 0.1 {
            assert!((sim / j - 1.0).abs() < 0.02, "{r:?}");
        }
    }
    assert!(dir.join("d_tau_v0.2.svg").exists());
}

#[test]
fn compare_table_has_every_published_row_and_the_shape_holds() {
    let dir = scratch("lab_compare");
    // The stop-and-wait loop: the claims below are of docs/EXPERIMENTS.md's first table.
    let md = lab(
        &["compare", "--seeds", "1", "--loop", "stop-and-wait"],
        &dir,
    );
    for label in [
        "no delay, no GSM",
        "iSpace delay, no GSM",
        "iSpace delay, GSM (2-D table)",
        "delay + 0.35 s, no GSM",
        "delay + 0.35 s, GSM",
        "kappa = 0.0",
        "kappa = 1.8573",
        "kappa = 11.5607",
        "tau = 210.0 ms",
        "tau = 236.9 ms",
        "tau = 281.0 ms",
    ] {
        assert!(md.contains(label), "missing row {label}\n{md}");
    }
    let rows = csv(&dir.join("compare.csv"));
    assert_eq!(rows.len(), 19);
    let j = |label: &str| -> f64 {
        rows.iter().find(|r| r[1] == label).unwrap()[7]
            .parse()
            .unwrap()
    };
    assert!((j("no delay, no GSM") - 1.0).abs() < 0.05);
    assert!(j("iSpace delay, GSM (2-D table)") < 0.5 * j("iSpace delay, no GSM"));
    assert!(j("delay + 0.35 s, GSM") < 0.1 * j("delay + 0.35 s, no GSM"));
    // Every row's scenario is written, and `ispace sim --scenario` replays it (one seed:
    // the row's mean is that run).
    let row = rows.iter().find(|r| r[1] == "delay + 0.35 s, GSM").unwrap();
    let name = row[14].trim_end_matches(".svg");
    let file = dir.join("scenarios").join(format!("{name}.toml"));
    let replay = ispace_integration::ispace_sim(
        &dir.join("replay"),
        &["--scenario", file.to_str().unwrap()],
    );
    assert_eq!(format!("{:.4}", replay["j"].as_f64().unwrap()), row[7]);
    let scenarios = std::fs::read_dir(dir.join("scenarios")).unwrap().count();
    assert_eq!(scenarios, rows.len());
    // The improved middleware beats the GSM on both sets (seed 1; 5-seed means in
    // docs/EXPERIMENTS.md).
    assert!(
        j("iSpace delay, gsm+ (model FP + look-ahead GS)") < j("iSpace delay, GSM (2-D table)")
    );
    assert!(j("delay + 0.35 s, gsm+ (model FP + look-ahead GS)") < j("delay + 0.35 s, GSM"));
    // Vector Pursuit behind the GSM completes both sets with a bounded cost (seed 1 here:
    // docs/EXPERIMENTS.md has the 5-seed means).
    for label in [
        "iSpace delay, GSM, Vector Pursuit tracker",
        "delay + 0.35 s, GSM, Vector Pursuit tracker",
    ] {
        assert!(
            j(label).is_finite() && j(label) < j("iSpace delay, no GSM"),
            "{label}"
        );
    }
    for r in &rows {
        let svg = std::fs::read_to_string(dir.join(&r[14])).unwrap();
        assert_eq!(
            svg.matches("stroke-dasharray").count() % 3,
            0,
            "boundaries on 3 time panels"
        );
        assert!(svg.contains("Tracking error") && svg.contains("Accumulated error"));
    }
}

#[test]
fn gain_table_is_monotone_in_tau_and_matches_bisection() {
    let dir = scratch("lab_gain");
    lab(
        &[
            "gain-table",
            "--kappa",
            "0,1.8573,5,11.5607",
            "--tau",
            "0:0.8:17",
        ],
        &dir,
    );
    let rows = csv(&dir.join("k_new_2d.csv"));
    assert_eq!(rows.len(), 4 * 17);
    let f = |r: &Vec<String>, i: usize| r[i].parse::<f64>().unwrap();
    for k in ["0", "1.8573", "5", "11.5607"] {
        let col: Vec<&Vec<String>> = rows.iter().filter(|r| r[0] == k).collect();
        for w in col.windows(2) {
            assert!(
                f(w[1], 2) <= f(w[0], 2) + 1e-12,
                "K_new rises with tau at kappa {k}"
            );
        }
        assert!(col.iter().all(|r| (f(r, 2) - f(r, 3)).abs() < 2e-3));
    }
    let one = csv(&dir.join("k_new_1d.csv"));
    assert_eq!(one.len(), 3 * 17 + 3 * 4);
}

#[test]
fn tune_json_has_the_table_and_the_qc_fit() {
    let o = Command::new(bin("ispace"))
        .args(["lab", "tune", "--algorithm", "qc", "--json", "--no-lag"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["algorithm"], "qc");
    assert_eq!(v["r_path"].as_array().unwrap().len(), 4);
    assert_eq!(v["s_ugv"].as_array().unwrap().len(), 7);
    // `d0` is indexed [r_path][s_ugv] (the `--help` says so): 4 rows of 7.
    let d0 = v["d0"].as_array().unwrap();
    assert_eq!(d0.len(), 4);
    let s_ugv: Vec<f64> = v["s_ugv"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_f64().unwrap())
        .collect();
    let cell = |i: usize, j: usize| d0[i][j].as_f64().expect("a value in every QC cell");
    for (j, s) in s_ugv.iter().enumerate() {
        // QC's d0* grows with the radius (its speed law shortens the step on tight
        // circles): two to three and a half times from 0.15 to 1.8 m.
        let growth = cell(3, j) / cell(0, j);
        assert!((2.0..=3.5).contains(&growth), "s {s}: {growth}");
    }
    // The floor is below the step: the smallest circle's d0* at s_UGV = 0.01 m.
    assert!(cell(0, 0) < s_ugv[0], "{}", cell(0, 0));
    let help = Command::new(bin("ispace"))
        .args(["lab", "tune", "--help"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&help.stdout).contains("[r_path][s_ugv]"));
    let fits = v["dmax_beta"].as_array().unwrap();
    assert!(!fits.is_empty());
    for f in fits {
        assert!(f["d_max"].as_f64().unwrap() > 0.0 && f["d_min"].as_f64().unwrap() > 0.0);
        assert!(f["clamped"].is_boolean(), "{f}");
    }
    // VP: a table at its gain k; a k outside its domain is a config error.
    let o = Command::new(bin("ispace"))
        .args(["lab", "tune", "--algorithm", "vp", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["algorithm"], "vp");
    assert_eq!(v["vp_k"].as_f64(), Some(4.0));
    let d0 = v["d0"].as_array().unwrap();
    assert_eq!(d0.len(), 4);
    assert!(d0.iter().all(|row| row.as_array().unwrap().len() == 7));
    assert!(d0[2][0].as_f64().is_some(), "R 1.2, s 0.01: {v}");
    assert!(v.get("dmax_beta").is_none());
    let o = Command::new(bin("ispace"))
        .args(["lab", "tune", "--algorithm", "vp", "--vp-k", "1", "--json"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&o.stderr).trim().lines().count(), 1);
}

#[test]
fn tune_vp_validation_runs_vp_and_marks_the_tuned_value() {
    let dir = scratch("lab_tune_vp");
    let md = lab(
        &[
            "tune",
            "--algorithm",
            "vp",
            "--r-path",
            "1.0",
            "--s-ugv",
            "0.009",
            "--d0",
            "0.08,0.4",
        ],
        &dir,
    );
    assert!(md.contains("VP (k 4) on halfcircle"), "{md}");
    let rows = csv(&dir.join("validation.csv"));
    assert_eq!(rows.len(), 2, "{rows:?}");
    let j1: Vec<f64> = rows.iter().map(|r| r[1].parse().unwrap()).collect();
    assert!(j1.iter().all(|v| v.is_finite() && *v > 0.0), "{j1:?}");
    // A longer look-ahead cuts the half circle more.
    assert!(j1[0] < j1[1], "{j1:?}");
    assert!(rows.iter().all(|r| r[3] == "true"), "{rows:?}");
    let svg = std::fs::read_to_string(dir.join("validation.svg")).unwrap();
    assert_eq!(svg.matches("stroke-dasharray").count(), 1);
}

#[test]
fn tune_lag_is_the_default_and_no_lag_gives_the_ideal_table() {
    let run = |extra: &[&str]| -> Value {
        let o = Command::new(bin("ispace"))
            .args(["lab", "tune", "--algorithm", "pp", "--json"])
            .args(["--r-path", "0.6,1.2", "--s-ugv", "0.01,0.05"])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let lagged = run(&[]);
    // The time constant comes from the UGV model, calibrated to Chapter II's 0.2756 s.
    let tau = lagged["lag"]["tau"].as_f64().unwrap();
    assert!((tau - 0.2756).abs() < 2e-3, "tau {tau}");
    assert_eq!(lagged["lag"]["period"].as_f64(), Some(0.1));
    let ideal = run(&["--no-lag"]);
    assert!(ideal["lag"].is_null() && ideal.get("d0_ideal").is_none());
    assert_eq!(lagged["d0_ideal"], ideal["d0"]);
    // The lag changes the table (the spin-up transient is what "fewest steps" ranks).
    assert_ne!(lagged["d0"], ideal["d0"]);
    // `--tau-lag` is not hyphen-tolerant (`--tau-lag -1` is clap's "unexpected argument"):
    // the `=` form reaches the check of the lag itself.
    let o = Command::new(bin("ispace"))
        .args(["lab", "tune", "--json", "--tau-lag=-1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(
        err.trim(),
        "ispace: error: --period/--tau-lag: period must be > 0 and tau >= 0"
    );
}

#[test]
fn tune_qc_validation_sweeps_d_max_and_marks_the_tuned_value() {
    let dir = scratch("lab_tune_qc");
    let md = lab(
        &[
            "tune",
            "--algorithm",
            "qc",
            "--r-path",
            "0.15,0.6,1.2",
            "--s-ugv",
            "0.01",
            "--d0",
            "0.08,0.2,0.4",
        ],
        &dir,
    );
    assert!(md.contains("with the speed lag") && md.contains("ideal map"));
    let rows = csv(&dir.join("qc_validation.csv"));
    assert_eq!(rows.len(), 3, "{rows:?}");
    let d: Vec<f64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    assert_eq!(d, [0.08, 0.2, 0.4]);
    let j1: Vec<f64> = rows.iter().map(|r| r[3].parse().unwrap()).collect();
    let j1n: Vec<f64> = rows.iter().map(|r| r[4].parse().unwrap()).collect();
    assert!(j1.iter().chain(&j1n).all(|v| v.is_finite() && *v > 0.0));
    // The look-ahead reaches the controller: without noise a longer d_max cuts the
    // half circle's corner more (J1 grows), and camera noise costs at a short d_max.
    assert!(j1[0] < j1[1] && j1[1] < j1[2], "{j1:?}");
    assert!(j1n[0] > j1[0], "{j1n:?} {j1:?}");
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("qc_validation.json")).unwrap())
            .unwrap();
    assert_eq!(v["rows"].as_array().unwrap().len(), 3);
    let tuned = v["tuned"]["d_max"].as_f64().unwrap();
    assert!(tuned > 0.0 && v["tuned"]["d_min"].as_f64().unwrap() > 0.0);
    // The tuned d_max is marked on the cost curve (the dashed line).
    let svg = std::fs::read_to_string(dir.join("qc_validation.svg")).unwrap();
    assert_eq!(svg.matches("stroke-dasharray").count(), 1);
    assert!(md.contains(&format!("d_max {tuned:.3} m")), "{md}");
}

#[test]
fn fp_sweep_shows_fp_removing_the_delay_penalty() {
    let dir = scratch("lab_fp");
    lab(
        &[
            "fp-sweep",
            "--mass",
            "1.5,15.5",
            "--km",
            "0.5e-3,2e-3",
            "--tau",
            "0,0.6",
        ],
        &dir,
    );
    let rows = csv(&dir.join("fp_sweep.csv"));
    assert_eq!(rows.len(), 2 * 2 * 2 * 2);
    let j2 = |fp: &str, m: &str, km: &str, tau: &str| -> f64 {
        rows.iter()
            .find(|r| r[0] == fp && r[1] == m && r[2] == km && r[3] == tau)
            .unwrap()[5]
            .parse()
            .unwrap()
    };
    for m in ["1.5", "15.5"] {
        for km in ["0.0005", "0.002"] {
            let (n0, n6, f6) = (
                j2("false", m, km, "0"),
                j2("false", m, km, "0.6"),
                j2("true", m, km, "0.6"),
            );
            assert!(n6 > 1.3 * n0, "delay must cost without FP: {n0} -> {n6}");
            assert!(f6 < n6, "FP must help at 0.6 s: {f6} vs {n6}");
        }
    }
    assert!(dir.join("j2_fp_tau0.6.svg").exists());
    // Every row names its scenario file, and `ispace sim --scenario` replays the row.
    let row = rows
        .iter()
        .find(|r| r[0] == "true" && r[1] == "15.5" && r[3] == "0.6")
        .unwrap();
    let file = dir.join(&row[7]);
    let replay = ispace_integration::ispace_sim(
        &dir.join("replay"),
        &["--scenario", file.to_str().unwrap()],
    );
    assert_eq!(format!("{:.4}", replay["j2"].as_f64().unwrap()), row[5]);
    assert_eq!(replay["scenario"]["robot"]["m_c"], 15.5);
}

#[test]
fn response_time_grows_with_mass_and_falls_with_motor_constant() {
    let dir = scratch("lab_rt");
    lab(
        &[
            "response-time",
            "--mass",
            "1.5,8.5,15.5",
            "--km",
            "0.25e-3,1e-3,2e-3",
            "--tau",
            "0,0.4",
        ],
        &dir,
    );
    let rows = csv(&dir.join("t_ugv.csv"));
    let t = |m: &str, k: &str| -> f64 {
        rows.iter().find(|r| r[0] == m && r[1] == k).unwrap()[2]
            .parse()
            .unwrap()
    };
    assert!(t("1.5", "0.001") < t("8.5", "0.001") && t("8.5", "0.001") < t("15.5", "0.001"));
    assert!(t("8.5", "0.00025") > t("8.5", "0.001") && t("8.5", "0.001") > t("8.5", "0.002"));
    assert!(dir.join("j2_nofp_tugv_tau.svg").exists());
}
