//! One scenario from the command line to every process: `ispace run` and `ispace sim` write
//! the scenario they ran as OUT/scenario.toml, a scenario file replays bit for bit in
//! virtual time, over real UDP it scores like the simulation, and under `ispace run` every
//! setting reaches the plant, the controller and the proxy alike.

use ispace_integration::{ispace_run, ispace_sim, read_json, scratch};
use serde_json::Value;

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"))
}

#[test]
fn a_scenario_file_replays_the_flags_bit_for_bit_in_virtual_time() {
    let flags = [
        "--path",
        "turn90",
        "--seed",
        "5",
        "--loss",
        "0.05",
        "--duplicate-down",
        "0.1",
        "--extra-delay",
        "0.1",
        "--goal-radius",
        "0.08",
        "--noise",
        "--middleware",
        "gsm+",
        "--period",
        "0.02",
    ];
    let a = scratch("scenario_flags");
    let by_flags = ispace_sim(&a, &flags);
    let file = a.join("scenario.toml");
    let b = scratch("scenario_file");
    let by_file = ispace_sim(&b, &["--scenario", file.to_str().unwrap()]);
    assert_eq!(by_flags["scenario"], by_file["scenario"]);
    for k in ["j", "j1", "j2", "rtt_mean_s"] {
        assert_eq!(f(&by_flags, k).to_bits(), f(&by_file, k).to_bits(), "{k}");
    }
    assert_eq!(by_flags["samples"], by_file["samples"]);
    assert_eq!(by_flags["network"], by_file["network"]);
    let csv = |d: &std::path::Path| std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    assert_eq!(csv(&a), csv(&b));
    // The flags did reach the run: the loss dropped datagrams, the period is 20 ms.
    assert!(
        by_flags["network"]["up"]["dropped"]["loss"]
            .as_u64()
            .unwrap()
            > 0,
        "{by_flags}"
    );
    assert_eq!(f(&by_flags, "period_s"), 0.02);
    // A flag given with the file overrides it.
    let c = scratch("scenario_override");
    let seed6 = ispace_sim(&c, &["--scenario", file.to_str().unwrap(), "--seed", "6"]);
    assert_eq!(seed6["scenario"]["seed"], 6);
    assert_ne!(f(&seed6, "j").to_bits(), f(&by_file, "j").to_bits());
}

#[test]
fn run_and_sim_of_one_scenario_file_agree_on_j() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("scenario_agree");
    let file = dir.join("stable.toml");
    std::fs::write(
        &file,
        "path = \"turn90\"\nseed = 3\n[network]\nrtt = \"const:0.1\"\n[controller]\nmiddleware = \"gsm\"\n",
    )
    .unwrap();
    let f_arg = file.to_str().unwrap();
    let sim = ispace_sim(&dir.join("sim"), &["--scenario", f_arg]);
    let run = ispace_run(&dir.join("run"), &["--scenario", f_arg]);
    assert_eq!(run["reached_goal"], true, "{run}");
    assert_eq!(sim["scenario"], run["scenario"]);
    // Measured here: run J +3.5 % over sim J (0.8108-0.8109 against 0.7837) in 4 runs: a
    // constant 0.1 s RTT leaves little to scheduling noise, so one attempt is honest.
    let (js, jr) = (f(&sim, "j"), f(&run, "j"));
    println!(
        "one scenario file: J sim {js:.4} run {jr:.4} ({:+.1} %)",
        (jr / js - 1.0) * 100.0
    );
    assert!((jr / js - 1.0).abs() < 0.10, "J sim {js} run {jr}");
}

#[test]
fn every_setting_reaches_every_process_under_ispace_run() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("scenario_reaches");
    let s = ispace_run(
        &dir,
        &[
            "--path",
            "turn90",
            "--goal-radius",
            "0.2",
            "--period",
            "0.02",
            "--alpha",
            "0.4",
            "--watchdog",
            "0.8",
            "--rtt",
            "const:0.05",
            "--loss-up",
            "0.01",
            "--epsilon",
            "0.1",
            "--max-sessions",
            "7",
            "--seed",
            "4",
        ],
    );
    let written: Value = {
        let text = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
        serde_json::to_value(common::scenario::Scenario::from_toml(&text).unwrap()).unwrap()
    };
    assert_eq!(s["scenario"], written);
    for child in ["plant.json", "controller.json", "proxy.json"] {
        let r = read_json(&dir.join(child));
        assert_eq!(r["scenario"], written, "{child} ran another scenario");
    }
    assert_eq!(written["goal_radius"], 0.2);
    assert_eq!(written["controller"]["tracker"]["qc"]["alpha"], 0.4);
    assert_eq!(written["network"]["up"]["loss"], 0.01);
    // The plant used them: the 20 ms period, and it stopped within the wide goal radius,
    // the controller's FLAG_DONE and its own goal check agreeing on the same 0.2 m.
    assert_eq!(f(&s, "period_s"), 0.02);
    assert_eq!(s["reached_goal"], true, "{s}");
    let end = &s["final_pose"];
    let (x, y) = (f(end, "x"), f(end, "y"));
    let path = common::path::Path::builtin("turn90").unwrap();
    let [gx, gy] = path.end();
    let miss = (x - gx).hypot(y - gy);
    assert!(
        miss < 0.2 + f(&s, "coast_m") + 0.01,
        "stopped {miss} m from the goal"
    );
}
