use super::*;
use crate::plant_core::PlantMode;

fn no_files(name: &str) -> Result<Vec<u8>, String> {
    Err(format!("{name}: no file system in this test"))
}

#[test]
fn the_default_scenario_validates_and_round_trips_through_toml() {
    let s = Scenario::default();
    s.validate().unwrap();
    let text = s.to_toml();
    assert_eq!(Scenario::from_toml(&text).unwrap(), s, "{text}");
    // An empty file is the default scenario.
    assert_eq!(Scenario::from_toml("").unwrap(), s);
}

#[test]
fn every_section_round_trips_with_values_off_their_defaults() {
    let mut s = Scenario {
        path: "turn90".into(),
        seed: 7,
        goal_radius: 0.2,
        robot: RobotSource::Params(UgvParams {
            m_c: 2.0,
            ..UgvParams::ana2()
        }),
        ..Scenario::default()
    };
    s.plant.period = 0.02;
    s.plant.noise = true;
    s.plant.weights = Some(CostWeights { w1: 1.0, w2: 2.0 });
    s.controller.middleware = MiddlewareKind::GSM_PLUS;
    s.controller.gain_table = GainTable::KappaFixed(1.8573);
    s.controller.nte_window = Some(5);
    s.controller.tracker.kind = TrackerName::Vp;
    s.controller.tracker.vp.k = f64::INFINITY;
    s.network.rtt = RttSpec::Const(0.3);
    s.network.extra_delay = 0.35;
    s.network.split = SplitPolicy::Fraction(0.5);
    s.network.up.loss = 0.05;
    s.network.down.gilbert = Some(crate::rtt::Gilbert::parse("0.01,0.3").unwrap());
    let text = s.to_toml();
    assert_eq!(Scenario::from_toml(&text).unwrap(), s, "{text}");
}

#[test]
fn unknown_keys_and_bad_values_are_errors_that_name_the_flag() {
    let e = Scenario::from_toml("[plant]\nperiod = 0\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("--period") && e.contains("plant.period"), "{e}");
    let e = Scenario::from_toml("[plant]\nperoid = 0.01\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("peroid"), "{e}");
    let e = Scenario::from_toml("[network]\nrtt = \"gauss:1\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("gauss"), "{e}");
    let e = Scenario::from_toml("[controller]\nmiddleware = \"magic\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("magic"), "{e}");
    let e = Scenario::from_toml("[network.up]\nloss = 2\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("loss"), "{e}");
}

#[test]
fn shared_settings_reach_both_roles() {
    let s = Scenario {
        goal_radius: 0.2,
        path: "halfcircle".into(),
        ..Scenario::default()
    };
    let r = Resolved::new(s, &mut no_files).unwrap();
    let (p, c) = (
        r.plant_config(&crate::baseline::weights(&r)),
        r.controller_config(),
    );
    assert_eq!((p.goal_radius, c.goal_radius), (0.2, 0.2));
    assert_eq!(c.path.name(), "halfcircle");
    assert_eq!(c.drive.r(), r.robot.r);
}

#[test]
fn the_model_based_fp_runs_the_scenario_robot() {
    let mut s = Scenario::default();
    s.controller.middleware = MiddlewareKind::GSM_PLUS;
    let heavy = UgvParams {
        m_c: 3.0,
        ..UgvParams::ana2()
    };
    s.robot = RobotSource::Params(heavy.clone());
    let r = Resolved::new(s, &mut no_files).unwrap();
    assert_eq!(r.controller_config().gsm.robot, Some(heavy));
}

#[test]
fn files_are_read_through_the_caller() {
    let mut s = Scenario {
        path: "p.csv".into(),
        ..Scenario::default()
    };
    s.network.rtt = RttSpec::Trace("t.txt".into());
    let mut read = |name: &str| -> Result<Vec<u8>, String> {
        match name {
            "p.csv" => Ok(b"x,y\n0,0\n1,0\n".to_vec()),
            "t.txt" => Ok(b"0.1\n0.2\n".to_vec()),
            other => Err(format!("{other}: missing")),
        }
    };
    let r = Resolved::new(s.clone(), &mut read).unwrap();
    assert!((r.path.length() - 1.0).abs() < 1e-12);
    assert_eq!(r.network_config().rtt_model().unwrap().next_rtt(), 0.1);
    s.key_file = Some("k".into());
    let e = Resolved::new(s, &mut read).unwrap_err().to_string();
    assert!(e.contains("--key-file k"), "{e}");
}

#[test]
fn the_gs_top_speed_reaches_the_controller() {
    let mut s = Scenario::default();
    s.controller.k_max = 0.3;
    let r = Resolved::new(s, &mut no_files).unwrap();
    assert_eq!(r.controller_config().gsm.k_max, 0.3);
}

#[test]
fn the_network_alone_reads_only_the_rtt_file() {
    let mut s = Scenario {
        path: "only-on-the-plant.csv".into(),
        key_file: Some("only-on-the-plant.key".into()),
        ..Scenario::default()
    };
    s.network.rtt = RttSpec::Trace("t.txt".into());
    let mut read = |name: &str| -> Result<Vec<u8>, String> {
        match name {
            "t.txt" => Ok(b"0.25\n".to_vec()),
            other => Err(format!("{other} is not on this host")),
        }
    };
    let net = NetworkConfig::from_scenario(&s, &mut read).unwrap();
    assert_eq!(net.rtt_model().unwrap().next_rtt(), 0.25);
    assert!(Resolved::new(s, &mut read).is_err());
}

#[test]
fn an_endpoint_does_not_need_the_rtt_file() {
    let mut s = Scenario::default();
    s.network.rtt = RttSpec::Hist("only-on-the-proxy.csv".into());
    assert!(Resolved::endpoint(s.clone(), &mut no_files).is_ok());
    let e = Resolved::new(s, &mut no_files).unwrap_err().to_string();
    assert!(e.contains("only-on-the-proxy.csv"), "{e}");
}

#[test]
fn a_playout_delay_must_be_shorter_than_the_watchdog() {
    for mw in ["playout", "hold"] {
        let text = format!(
            "[plant]\nwatchdog = 0.5\n[controller]\nmiddleware = \"{mw}\"\nplayout_delay = 0.6\n"
        );
        let e = Scenario::from_toml(&text).unwrap_err().to_string();
        assert!(
            e.contains("--playout-delay") && e.contains("watchdog"),
            "{e}"
        );
    }
    let ok =
        "[plant]\nwatchdog = 1.2\n[controller]\nmiddleware = \"playout\"\nplayout_delay = 0.6\n";
    assert!(Scenario::from_toml(ok).is_ok());
    // Other middlewares do not hold commands: the setting is unused and not checked.
    let gsm = "[plant]\nwatchdog = 0.5\n[controller]\nplayout_delay = 0.6\n";
    assert!(Scenario::from_toml(gsm).is_ok());
}

#[test]
fn the_playout_delay_reaches_the_plant_only_with_the_playout_middleware() {
    let mut s =
        Scenario::from_toml("[controller]\nmiddleware = \"playout\"\nplayout_delay = 0.3\n")
            .unwrap();
    let r = Resolved::new(s.clone(), &mut no_files).unwrap();
    assert_eq!(
        r.plant_config(&crate::baseline::weights(&r)).mode,
        PlantMode::Hold { delay: 0.3 }
    );
    let c = r.controller_config().middleware;
    assert_eq!((c.kind, c.playout_delay), (MiddlewareKind::PLAYOUT, 0.3));
    s.controller.middleware = MiddlewareKind::REPLAY;
    let r = Resolved::new(s.clone(), &mut no_files).unwrap();
    assert_eq!(
        r.plant_config(&crate::baseline::weights(&r)).mode,
        PlantMode::Apply
    );
    s.controller.playout_delay = -0.1;
    let e = s.validate().unwrap_err().to_string();
    assert_eq!(
        e,
        "--playout-delay (controller.playout_delay): -0.1 must be in [0, 3600] s"
    );
}
