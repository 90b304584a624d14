//! Reference streaming over real UDP: `ispace run --middleware stream` runs the plant, the
//! delay proxy and the controller as processes on loopback; every reply but a last
//! `FLAG_DONE` one carries a plan, the plant tracks it to the goal and ends stopped, and
//! the run scores as its virtual-time twin does.

use ispace_integration::{ispace_run, ispace_sim, read_json, scratch};

#[test]
fn streamed_plans_drive_the_real_binaries_to_the_goal() {
    let _rt = ispace_integration::realtime();
    let args = ["--path", "turn90", "--middleware", "stream", "--seed", "2"];
    let dir = scratch("stream_run");
    let run = ispace_run(&dir, &args);
    assert_eq!(run["reached_goal"], true, "{run}");
    assert_eq!(run["finish"], "goal", "{run}");
    assert_eq!(run["plan_ends"], 0, "{run}");
    assert_eq!(run["watchdog_stops"], 0, "{run}");
    let ctrl = read_json(&dir.join("controller.json"));
    let c = &ctrl["counters"];
    let (plans, replies) = (c["plans"].as_u64().unwrap(), c["replies"].as_u64().unwrap());
    // Every reply carries a plan but the `FLAG_DONE` one and those withheld until the
    // plant's address was validated (docs/PROTOCOL.md §12.3: in the periodic loop, the
    // default, a round trip of replies leaves before the first report comes back).
    let withheld = c["plans_withheld"].as_u64().unwrap();
    assert!(plans > 5 && plans + withheld + 1 >= replies, "{c}");
    assert!(withheld < 30, "{c}");
    assert!(c["plan_points"].as_u64().unwrap() > 10 * plans, "{c}");
    // The robot ends stopped: the last trajectory row commands nothing and barely moves.
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let (v, omega, v_ref, omega_ref) = (last[4], last[5], last[6], last[7]);
    assert_eq!((v_ref, omega_ref), (0.0, 0.0), "{csv}");
    assert!(v.abs() < 1e-3 && omega.abs() < 1e-2, "{v} {omega}");
    // Its twin in virtual time scores the same within 10 %.
    let sim = ispace_sim(&scratch("stream_sim"), &args);
    let (js, jr) = (sim["j"].as_f64().unwrap(), run["j"].as_f64().unwrap());
    println!(
        "stream: J sim {js:.4} run {jr:.4} ({:+.1} %)",
        (jr / js - 1.0) * 100.0
    );
    assert!((jr / js - 1.0).abs() < 0.10, "J sim {js} run {jr}");
}
