//! Tests of the GSM configuration ([`GainTable::parse`], [`GsmConfig::preset`]) and the
//! [`Gsm`] pipeline (NTE -> FP -> tracker -> GS).

use super::*;
use crate::tracker::TrackerOutput;
use proto::geom::{Command, Pose};

fn out(v: f64, curvature: f64) -> TrackerOutput {
    TrackerOutput {
        cmd: Command::new(v, v * curvature),
        curvature,
        reference: [0.0, 0.0],
        reference_d: 0.0,
    }
}

fn gsm_with(preset: &str, table: GainTable, rtts: &[f64]) -> Gsm {
    let mut cfg = GsmConfig::preset(preset).unwrap();
    cfg.gain_table = table;
    let mut g = Gsm::new(cfg);
    for &r in rtts {
        g.handle_rtt(r);
    }
    g
}

#[test]
fn parse_gain_tables() {
    assert_eq!(GainTable::parse("2d").unwrap(), GainTable::TwoD);
    assert_eq!(GainTable::parse(" 2D ").unwrap(), GainTable::TwoD);
    assert_eq!(GainTable::parse("bisection").unwrap(), GainTable::Bisection);
    assert_eq!(
        GainTable::parse("kappa=1.8573").unwrap(),
        GainTable::KappaFixed(1.8573)
    );
    assert_eq!(
        GainTable::parse("kappa=-2").unwrap(),
        GainTable::KappaFixed(2.0)
    );
    assert_eq!(
        GainTable::parse("tau=0.2369").unwrap(),
        GainTable::TauFixed(0.2369)
    );
    assert_eq!(
        GainTable::parse("tau=0.281s").unwrap(),
        GainTable::TauFixed(0.281)
    );
    let GainTable::TauFixed(t) = GainTable::parse("tau=236.9ms").unwrap() else {
        panic!("not tau")
    };
    assert!((t - 0.2369).abs() < 1e-15);
    for t in [
        GainTable::TwoD,
        GainTable::KappaFixed(11.5607),
        GainTable::TauFixed(0.21),
    ] {
        assert_eq!(GainTable::parse(&t.to_string()).unwrap(), t);
    }
}

#[test]
fn parse_errors_name_the_value() {
    for (input, needle) in [
        ("3d", "`3d`"),
        ("", "unknown gain table"),
        ("kappa=abc", "`abc`"),
        ("kappa=nan", "`nan`"),
        ("kappa=", "bad curvature"),
        ("tau=-0.1", "`-0.1`"),
        ("tau=inf", "`inf`"),
        ("tau=12xs", "`12xs`"),
        ("tau=ms", "`ms`"),
    ] {
        let e = GainTable::parse(input).unwrap_err().to_string();
        assert!(e.contains(needle), "{input:?} -> {e}");
        assert!(e.starts_with("gain table: "), "{e}");
    }
}

#[test]
fn presets() {
    let flags = |n: &str| {
        let c = GsmConfig::preset(n).unwrap();
        assert_eq!(c.epsilon, 0.12);
        assert_eq!(c.k_max, 1.0);
        assert_eq!(c.fp_source, FpSource::Reference);
        assert_eq!(c.gain_table, GainTable::TwoD);
        assert_eq!(c.nte_window, DEFAULT_NTE_WINDOW);
        c.validate().unwrap();
        (c.use_fp, c.use_gs)
    };
    assert_eq!(flags("gsm"), (true, true));
    assert_eq!(flags("gs"), (false, true));
    assert_eq!(flags("fp"), (true, false));
    assert_eq!(flags("none"), (false, false));
    assert_eq!(GsmConfig::default(), GsmConfig::preset("GSM").unwrap());
    let e = GsmConfig::preset("smith").unwrap_err().to_string();
    assert!(
        e.contains("`smith`") && e.contains("gsm, gsm+, gs, fp, none"),
        "{e}"
    );
    // gsm+: the full GSM with the model-based FP and the look-ahead GS.
    let plus = GsmConfig::preset("gsm+").unwrap();
    assert!(plus.use_fp && plus.use_gs && plus.look_ahead);
    assert_eq!(plus.fp_source, FpSource::Model);
    assert!(plus.robot.is_some());
}

#[test]
fn validate_rejects_bad_numbers() {
    let base = GsmConfig::default();
    let cases = [
        (
            GsmConfig {
                epsilon: 0.0,
                ..base.clone()
            },
            "middleware: epsilon 0 must be finite and > 0 (m)",
        ),
        (
            GsmConfig {
                k_max: f64::NAN,
                ..base.clone()
            },
            "middleware: k_max NaN must be finite and > 0 (m/s)",
        ),
        (
            GsmConfig {
                nte_window: 0,
                ..base.clone()
            },
            "middleware: nte_window must be at least 1",
        ),
        (
            GsmConfig {
                gain_table: GainTable::TauFixed(-1.0),
                ..base.clone()
            },
            "gain table: bad delay `-1` in tau=",
        ),
        (
            GsmConfig {
                gain_table: GainTable::KappaFixed(f64::INFINITY),
                ..base.clone()
            },
            "gain table: bad curvature `inf` in kappa=",
        ),
    ];
    for (c, want) in cases {
        let e = c.validate().unwrap_err().to_string();
        assert_eq!(e, want, "{c:?}");
    }
}

#[test]
fn tau_hat_from_nte() {
    let g = gsm_with("gsm", GainTable::Bisection, &[]);
    assert_eq!(g.tau_hat(), 0.0);
    let mut g = gsm_with("gsm", GainTable::Bisection, &[0.21, 0.22, 0.30]);
    // median 0.22, mean 0.2433 -> mean.
    assert!((g.tau_hat() - 0.73 / 3.0).abs() < 1e-12);
    g.reset();
    assert_eq!(g.tau_hat(), 0.0);
}

#[test]
fn preprocess_predicts_with_chosen_source() {
    let pose = Pose::new(1.0, 0.0, 0.0);
    let applied = Command::new(0.4, 0.0);
    let measured = Command::new(0.2, 0.0);
    let g = gsm_with("gsm", GainTable::Bisection, &[0.25]);
    let p = g.preprocess(pose, applied, measured);
    assert!((p.x - 1.1).abs() < 1e-15 && p.y == 0.0);
    let mut g2 = g.clone();
    g2.config.fp_source = FpSource::Measured;
    assert!((g2.preprocess(pose, applied, measured).x - 1.05).abs() < 1e-15);
    // Off, or no delay yet: identity.
    let off = gsm_with("gs", GainTable::Bisection, &[0.25]);
    assert_eq!(off.preprocess(pose, applied, measured), pose);
    let fresh = gsm_with("gsm", GainTable::Bisection, &[]);
    assert_eq!(fresh.preprocess(pose, applied, measured), pose);
    // Non-finite velocity: identity, never NaN.
    let bad = Command::new(f64::NAN, 0.0);
    assert_eq!(g.preprocess(pose, bad, bad), pose);
}

#[test]
fn schedule_limits_speed_keeps_curvature() {
    let g = gsm_with("gsm", GainTable::TwoD, &[0.2; 5]);
    // Straight: K_new(0, 0.2) = 0.6 m/s.
    let c = g.schedule(&out(0.9, 0.0));
    assert!((c.v - 0.6).abs() < 1e-4 && c.omega == 0.0, "{c:?}");
    // Never speeds up past the tracker.
    assert_eq!(g.schedule(&out(0.45, 0.0)), Command::new(0.45, 0.0));
    // Curved: speed = K_new, omega = speed * kappa; reversing keeps the sign.
    let kap = 1.8573;
    let k = k_new_bisection(kap, 0.2, 0.12, 1.0);
    let c = g.schedule(&out(0.9, kap));
    assert!((c.v - k).abs() < 1e-3 && (c.omega - c.v * kap).abs() < 1e-15);
    let c = g.schedule(&out(-0.9, -kap));
    assert!((c.v + k).abs() < 1e-3 && (c.omega - c.v * -kap).abs() < 1e-15);
    // No RTT yet: K_new = k_max, so only the top speed binds.
    let fresh = gsm_with("gs", GainTable::TwoD, &[]);
    assert_eq!(fresh.schedule(&out(0.45, 3.0)), out(0.45, 3.0).cmd);
    assert_eq!(fresh.schedule(&out(1.5, 0.0)).v, 1.0);
    assert!((g.k_new(0.0) - 0.6).abs() < 1e-4);
}

#[test]
fn schedule_identity_when_off_and_guards() {
    let off = gsm_with("fp", GainTable::TwoD, &[0.5]);
    assert_eq!(off.schedule(&out(0.9, 2.0)), out(0.9, 2.0).cmd);
    let g = gsm_with("gsm", GainTable::TwoD, &[0.5]);
    let mut o = out(0.4, 1.0);
    o.cmd.v = f64::NAN;
    assert_eq!(g.schedule(&o), Command::STOP);
    assert_eq!(off.schedule(&o), Command::STOP);
    o.cmd = Command::new(0.3, f64::INFINITY);
    assert_eq!(g.schedule(&o), Command::STOP);
    // Curvature missing: recomputed from the command.
    let mut o = out(0.9, 2.0);
    o.curvature = f64::NAN;
    let c = g.schedule(&o);
    assert!((c.v - k_new_bisection(2.0, 0.5, 0.12, 1.0)).abs() < 1e-3);
    // Turn on the spot: v = 0, |omega tau_hat| <= epsilon.
    let o = TrackerOutput {
        cmd: Command::new(0.0, 2.0),
        curvature: f64::INFINITY,
        reference: [0.0, 0.0],
        reference_d: 0.0,
    };
    let c = g.schedule(&o);
    assert_eq!(c.v, 0.0);
    assert!((c.omega - 0.12 / 0.5).abs() < 1e-12);
}

#[test]
fn table_variants_through_gsm() {
    let rtts = [0.3; 3];
    for t in [
        GainTable::Bisection,
        GainTable::TwoD,
        GainTable::KappaFixed(1.8573),
        GainTable::TauFixed(0.3),
    ] {
        let g = gsm_with("gs", t.clone(), &rtts);
        assert_eq!(g.gain_schedule().table(), &t);
        let c = g.schedule(&out(1.0, 1.8573));
        let exact = k_new_bisection(1.8573, 0.3, 0.12, 1.0);
        assert!((c.v - exact).abs() < 1e-4, "{t}: {} vs {exact}", c.v);
    }
    // The table is built once and shared by clones.
    let g = gsm_with("gsm", GainTable::TwoD, &[]);
    let h = g.clone();
    assert!(Arc::ptr_eq(g.gain_schedule(), h.gain_schedule()));
    // GS off: no table is built.
    assert_eq!(
        gsm_with("fp", GainTable::TwoD, &[]).gain_schedule().knots(),
        0
    );
}

#[test]
fn a_prepared_config_shares_its_table_and_a_changed_one_builds_its_own() {
    let cfg = GsmConfig::default().prepared();
    let (a, b) = (Gsm::new(cfg.clone()), Gsm::new(cfg.clone()));
    assert!(Arc::ptr_eq(a.gain_schedule(), b.gain_schedule()));
    // Same settings, equal configurations, prepared or not.
    assert_eq!(cfg, GsmConfig::default());
    let other = GsmConfig {
        epsilon: 0.2,
        ..cfg.clone()
    };
    let c = Gsm::new(other);
    assert!(!Arc::ptr_eq(a.gain_schedule(), c.gain_schedule()));
    assert_eq!(
        **c.gain_schedule(),
        GainSchedule::new(&GainTable::TwoD, 0.2, DEFAULT_K_MAX)
    );
    // GS off: exact bisection, not the prepared table.
    let off = Gsm::new(GsmConfig {
        use_gs: false,
        ..cfg
    });
    assert!(off
        .gain_schedule()
        .is_for(&GainTable::Bisection, DEFAULT_EPSILON, DEFAULT_K_MAX));
}
