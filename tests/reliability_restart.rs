//! Watchdog and restarts with real processes: kill the controller mid-run and the
//! plant stops the robot within its watchdog (the stopping distance is measured from the
//! trajectory CSV), then resumes when a controller is back on the same address; restart
//! the plant and the controller sees a new epoch and resets that session; restart the
//! proxy and the loop recovers.

use ispace_integration::{controller, free_addr, plant, proxy, read_json, scratch};
use std::time::Duration;

struct Row {
    t: f64,
    x: f64,
    y: f64,
    v: f64,
    cmd: (f64, f64),
}

fn rows(csv: &std::path::Path) -> Vec<Row> {
    std::fs::read_to_string(csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l
                .split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect();
            Row {
                t: f[0],
                x: f[1],
                y: f[2],
                v: f[4],
                cmd: (f[6], f[7]),
            }
        })
        .collect()
}

#[test]
fn controller_killed_mid_run_the_watchdog_stops_the_robot_and_it_resumes() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_watchdog");
    let ctrl_addr = free_addr().to_string();
    let (mut ctrl, _) = controller(&ctrl_addr, &[]);
    let csv = dir.join("trajectory.csv");
    let summary = dir.join("plant.json");
    let mut plant = plant(
        &ctrl_addr,
        "127.0.0.1:0",
        &[
            "--csv",
            &csv.display().to_string(),
            "--summary-json",
            &summary.display().to_string(),
            "--progress",
            "0.05",
            "--max-time",
            "90",
        ],
    );
    plant.wait_progress(1.0);
    ctrl.kill();
    // Outage of 3 s: long enough for the 1 s watchdog and for the robot to come to rest.
    std::thread::sleep(Duration::from_secs(3));
    let (mut ctrl2, _) = controller(&ctrl_addr, &[]);
    let status = plant.wait_exit(Duration::from_secs(90));
    ctrl2.terminate();
    assert!(status.success());
    let s = read_json(&summary);
    assert_eq!(s["reached_goal"], true, "the loop did not resume: {s}");
    assert!(s["watchdog_stops"].as_u64().unwrap() >= 1, "{s}");

    // Only the run itself: after it ends (J2) the log continues with the stopped robot
    // coasting to rest, which is not the outage.
    let j2 = s["j2"].as_f64().unwrap();
    let r: Vec<Row> = rows(&csv)
        .into_iter()
        .filter(|x| x.t <= j2 + 1e-9)
        .collect();
    // The watchdog's STOP for the outage: the longest run of zero commands after the robot
    // was moving (a host stall of about 1 s can fire the watchdog briefly elsewhere).
    let moving = r.iter().position(|x| x.v > 0.1).unwrap();
    let mut stop = 0;
    let mut longest = 0;
    let mut i = moving;
    while i < r.len() {
        if r[i].cmd == (0.0, 0.0) {
            let n = r[i..].iter().take_while(|x| x.cmd == (0.0, 0.0)).count();
            if n > longest {
                (stop, longest) = (i, n);
            }
            i += n;
        } else {
            i += 1;
        }
    }
    assert!(longest > 100, "no stopped stretch of 1 s or more");
    // The last command applied before it (the controller's last answer).
    let last = (1..stop).rev().find(|&i| r[i].cmd != r[i - 1].cmd).unwrap();
    // The 1 s watchdog, judged on the plant's own ticks (rows), not against a clock: the
    // last command landed after the tick before it showed (row `last - 1`) and at or before
    // the tick it showed in (`last`); the watchdog fires at the first tick more than 1 s
    // after it landed (row `stop - 1`, whose row was written before the check: the STOP
    // shows in the next row). So the firing tick is more than 1 s after row `last - 1`,
    // and the tick before it at most 1 s after row `last`, however late a host stall made
    // any tick. (A last command equal to the one before it, which the CSV cannot tell
    // apart, would move `last` early; 1 m of progress is on an arc, where every command
    // differs.)
    assert!(stop >= last + 2, "rows {last} and {stop}");
    let waited = r[stop].t - r[last].t;
    let fired = r[stop - 1].t;
    assert!(
        fired - r[last - 1].t > 1.0,
        "the watchdog fired {} s after the tick before the last command landed: early",
        fired - r[last - 1].t
    );
    assert!(
        r[stop - 2].t - r[last].t <= 1.0 + 1e-6,
        "the watchdog had not fired {} s after the last command: late",
        r[stop - 2].t - r[last].t
    );
    // At rest: the first row after the stop with |v| < 5 mm/s (the wheel-speed loop's
    // 0.28 s time constant takes ~1.6 s more to reach 1 mm/s, moving < 1 mm).
    let rest = stop + r[stop..].iter().position(|x| x.v.abs() < 5e-3).unwrap();
    let d = |a: &Row, b: &Row| ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
    let braking = d(&r[stop], &r[rest]);
    let total = d(&r[last], &r[rest]);
    let speed = r[stop].v;
    assert!(
        r[rest].t - r[stop].t < 1.5,
        "took {} s to stop",
        r[rest].t - r[stop].t
    );
    assert!(braking < 0.2, "braking distance {braking} m");
    // It then stays stopped until the controller is back.
    let resumed = rest + r[rest..].iter().position(|x| x.cmd != (0.0, 0.0)).unwrap();
    let drift = d(&r[rest], &r[resumed]);
    assert!(drift < 0.01, "moved {drift} m while stopped");
    println!(
        "watchdog: fired {waited:.3} s after the last command at {speed:.3} m/s; braking {:.1} mm in {:.3} s; last command -> rest {:.1} mm; stopped {:.2} s until the new controller answered",
        braking * 1e3,
        r[rest].t - r[stop].t,
        total * 1e3,
        r[resumed].t - r[rest].t
    );
}

#[test]
fn restarted_plant_gets_a_new_epoch_and_its_session_is_reset() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_plant_restart");
    let report = dir.join("controller.json");
    let ctrl_addr = free_addr().to_string();
    let (mut ctrl, _) = controller(
        &ctrl_addr,
        &["--report-json", &report.display().to_string()],
    );
    let plant_addr = free_addr().to_string();
    for _ in 0..2 {
        let mut p = plant(&ctrl_addr, &plant_addr, &["--max-time", "1"]);
        // Cut by its 1 s time cap before the goal: exit 3, a run that missed its goal.
        assert_eq!(p.wait_exit(Duration::from_secs(20)).code(), Some(3));
    }
    ctrl.terminate();
    let c = read_json(&report)["counters"].clone();
    assert_eq!(c["sessions_opened"], 1, "{c}");
    assert_eq!(c["epoch_resets"], 1, "{c}");
    assert!(c["replies"].as_u64().unwrap() > 100, "{c}");
    println!("plant restart: {c}");
}

#[test]
fn restarted_proxy_the_loop_recovers() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_proxy_restart");
    let (mut ctrl, ctrl_addr) = controller("127.0.0.1:0", &["--path", "turn90"]);
    let ctrl_addr = ctrl_addr.to_string();
    let proxy_addr = free_addr().to_string();
    let proxy = |addr: &str| proxy(addr, &ctrl_addr, &["--rtt", "const:0.05"]).0;
    let mut px = proxy(&proxy_addr);
    let summary = dir.join("plant.json");
    // The stop-and-wait loop: the plant resends across the gap (the periodic loop, the
    // default, has no resend).
    let mut plant = plant(
        &proxy_addr,
        "127.0.0.1:0",
        &[
            "--loop",
            "stop-and-wait",
            "--path",
            "turn90",
            "--progress",
            "0.05",
            "--max-time",
            "60",
            "--summary-json",
            &summary.display().to_string(),
        ],
    );
    plant.wait_progress(0.3);
    px.kill();
    std::thread::sleep(Duration::from_millis(1500));
    let mut px2 = proxy(&proxy_addr);
    assert!(plant.wait_exit(Duration::from_secs(60)).success());
    px2.terminate();
    ctrl.terminate();
    let s = read_json(&summary);
    assert_eq!(s["reached_goal"], true, "{s}");
    assert!(s["resends"].as_u64().unwrap() >= 1, "{s}");
    println!(
        "proxy restart: reached goal, resends {}, watchdog stops {}, J {}",
        s["resends"], s["watchdog_stops"], s["j"]
    );
}
