//! The ROS 2 bridge (`plant --ros2`, docs/ROS2.md) over DDS, against `ispace robot --ros2`
//! (RustDDS on both sides) and against a foreign robot on Eclipse Cyclone DDS (Python).
//! Every DDS peer runs inside a network namespace the test makes, holding only its
//! loopback (asserted), so no discovery multicast reaches the machine's interfaces.

use ispace_integration::netns::{self, NetNs};
use ispace_integration::{
    bin, config_error_line, ispace_run, majority_of, python, read_json, realtime, scratch,
    skip_or_fail,
};
use serde_json::Value;
use std::net::SocketAddr;
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Cyclone DDS on the namespace's loopback, multicast on.
const CYCLONE_LO: &str = "<CycloneDDS><Domain><General><Interfaces>\
<NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>";

/// A namespace with only its loopback, or `None` (skipped; a failure under CI).
fn namespace(tag: &str) -> Option<NetNs> {
    if let Some(why) = netns::unavailable() {
        skip_or_fail(&why);
        return None;
    }
    let ns = NetNs::new(tag).expect("network namespace");
    ns.assert_interfaces(&["lo"]);
    Some(ns)
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// A controller in `ns` on a free loopback port, with `flags`.
fn controller(ns: &NetNs, flags: &[&str]) -> (ispace_integration::Proc, SocketAddr) {
    let mut p = ns.start(
        "controller",
        &[&["--listen", "127.0.0.1:0"], flags].concat(),
    );
    let a = p.listening();
    (p, a)
}

/// Run `plant --ros2 --controller TO FLAGS` in `ns` to its end; its summary.
fn run_plant(ns: &NetNs, to: SocketAddr, dir: &Path, flags: &[&str]) -> Value {
    let summary = dir.join("plant.json");
    let to = to.to_string();
    let s = summary.display().to_string();
    let args = [
        &["--ros2", "--controller", &to, "--summary-json", &s][..],
        flags,
    ]
    .concat();
    let out = ns
        .command(&bin("plant"), &args)
        .stdout(Stdio::null())
        .output()
        .expect("running plant");
    // Exit 3: the run missed its goal (the callers check `reached_goal` and `reason`).
    assert!(
        out.status.success() || out.status.code() == Some(3),
        "plant {args:?}: {}",
        out.status
    );
    read_json(&summary)
}

/// The commands a robot logged (`t,v,omega`, t in Unix seconds).
fn commands(log: &Path) -> Vec<(f64, f64, f64)> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<f64> = l.split(',').filter_map(|x| x.parse().ok()).collect();
            (f.len() == 3).then(|| (f[0], f[1], f[2]))
        })
        .collect()
}

/// Wait (up to `limit`) until the log holds a zero command at or after `since`; its time.
fn zero_after(log: &Path, since: f64, limit: Duration) -> Option<f64> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        let zero = commands(log)
            .into_iter()
            .find(|&(t, v, w)| t >= since && v == 0.0 && w == 0.0);
        if let Some((t, _, _)) = zero {
            return Some(t);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

#[test]
fn the_bridge_drives_the_ana2_over_dds_through_the_proxy_with_the_j_of_ispace_run() {
    let _rt = realtime();
    let Some(ns) = namespace("bridge") else {
        return;
    };
    let dir = scratch("ros2_bridge");
    // The iSpace delay law and GSM (the defaults), on the 90-degree turn.
    let scenario = ["--path", "turn90", "--seed", "3"];
    // Real time on a shared machine: a majority of three attempts, each against an
    // `ispace run` of its own just before it.
    majority_of("bridge J against ispace run", 3, |attempt| {
        let dir = dir.join(format!("attempt{attempt}"));
        let reference = ispace_run(&dir.join("run"), &scenario);
        let mut robot = ns.start("ispace", &[&["robot", "--ros2"][..], &scenario].concat());
        let (_ctl, ctl) = controller(&ns, &scenario);
        let ctl_s = ctl.to_string();
        let proxy_args = [
            &["--listen", "127.0.0.1:0", "--upstream", &ctl_s][..],
            &scenario,
        ]
        .concat();
        let mut proxy = ns.start("netem-proxy", &proxy_args);
        let via = proxy.listening();
        let s = run_plant(
            &ns,
            via,
            &dir,
            &[&scenario[..], &["--max-time", "30"]].concat(),
        );
        robot.terminate();
        assert_eq!(s["pose_source"], "odometry", "{s}");
        assert!(s["ros2"]["odometry_received"].as_u64().unwrap() > 50, "{s}");
        assert_eq!(s["ros2"]["publish_errors"], 0, "{s}");
        if s["reached_goal"] != true {
            return Err(format!("the goal was not reached: {s}"));
        }
        let (j, j_ref) = (s["j"].as_f64().unwrap(), reference["j"].as_f64().unwrap());
        let gap = (j - j_ref).abs() / j_ref;
        println!(
            "bridge over DDS: J {j:.4} (J1 {:.4}, J2 {:.2} s, RTT p50 {:.0} ms); ispace run: J {j_ref:.4} (J1 {:.4}, J2 {:.2} s); gap {:.1} %",
            s["j1"].as_f64().unwrap(),
            s["j2"].as_f64().unwrap(),
            s["rtt_p50_s"].as_f64().unwrap() * 1e3,
            reference["j1"].as_f64().unwrap(),
            reference["j2"].as_f64().unwrap(),
            gap * 100.0
        );
        if gap < 0.15 {
            Ok(())
        } else {
            Err(format!("J {j} vs ispace run {j_ref}: {:.1} %", gap * 100.0))
        }
    });
}

/// The foreign robot (`tests/python/ros2_unicycle.py`, Cyclone DDS) in `ns`, at the start
/// of `turn90`, logging the twists it gets to `log`, with `extra` flags.
fn foreign_robot(ns: &NetNs, log: &Path, extra: &[&str]) -> Option<ispace_integration::Proc> {
    let py = match python::python() {
        Ok(p) => p,
        Err(e) => {
            skip_or_fail(&format!(
                "no Python environment for the Cyclone DDS robot: {e}"
            ));
            return None;
        }
    };
    // The binaries first (built on first use, which may take long): the robot's
    // `--duration` runs from its start.
    bin("plant");
    let script = python::scripts().join("ros2_unicycle.py");
    let log_s = log.display().to_string();
    let args = [
        &[
            script.to_str().unwrap(),
            "--phi",
            "1.5707963267948966",
            "--twist-log",
            &log_s,
        ][..],
        extra,
    ]
    .concat();
    let mut child = ns
        .command(&py, &args)
        .env("CYCLONEDDS_URI", CYCLONE_LO)
        .stdout(Stdio::piped())
        .spawn()
        .expect("starting the Cyclone DDS robot");
    // Its reader and writer exist once it says `ready`.
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    use std::io::BufRead;
    out.read_line(&mut line).expect("the robot's stdout");
    assert_eq!(line.trim(), "ready", "the Cyclone DDS robot did not start");
    Some(ispace_integration::Proc(child))
}

#[test]
fn a_foreign_ros_2_robot_on_cyclone_dds_is_driven_to_the_goal() {
    let _rt = realtime();
    let Some(ns) = namespace("foreign") else {
        return;
    };
    let dir = scratch("ros2_foreign");
    let log = dir.join("twists.csv");
    let Some(mut robot) = foreign_robot(&ns, &log, &["--duration", "60"]) else {
        return;
    };
    let flags = ["--path", "turn90", "--rtt", "none"];
    let (_ctl, ctl) = controller(&ns, &flags);
    let s = run_plant(
        &ns,
        ctl,
        &dir,
        &[&flags[..], &["--max-time", "20"]].concat(),
    );
    let end = unix_now();
    robot.terminate();
    assert_eq!(s["reached_goal"], true, "{s}");
    assert!(s["ros2"]["odometry_received"].as_u64().unwrap() > 50, "{s}");
    let got = commands(&log);
    assert!(
        got.len() > 100,
        "{} twists reached the Cyclone DDS robot",
        got.len()
    );
    assert!(got.iter().any(|c| c.1 > 0.1), "no forward twist: {got:?}");
    let last = got.last().unwrap();
    assert_eq!(
        (last.1, last.2),
        (0.0, 0.0),
        "the last twist stops the robot"
    );
    assert!(last.0 <= end, "the stop came before the plant exited");
}

/// `ispace robot --ros2` in `ns` at the start of `turn90`, logging its commands to `log`,
/// with `extra` flags.
fn logging_ana2(ns: &NetNs, log: &Path, extra: &[&str]) -> ispace_integration::Proc {
    let log_s = log.display().to_string();
    let args = [
        &["robot", "--ros2", "--cmd-log", &log_s, "--path", "turn90"][..],
        extra,
    ]
    .concat();
    ns.start("ispace", &args)
}

#[test]
fn killing_the_controller_stops_the_robot_within_the_watchdog_time() {
    let _rt = realtime();
    let Some(ns) = namespace("kill") else { return };
    let dir = scratch("ros2_kill");
    let log = dir.join("cmds.csv");
    let flags = ["--path", "turn90", "--rtt", "none"];
    let mut robot = logging_ana2(&ns, &log, &[]);
    let (mut ctl, to) = controller(&ns, &flags);
    let watchdog = 0.3;
    let summary = dir.join("plant.json");
    let (to_s, sum_s, wd) = (
        to.to_string(),
        summary.display().to_string(),
        watchdog.to_string(),
    );
    let plant_args = [
        &["--ros2", "--controller", &to_s, "--summary-json", &sum_s][..],
        &["--watchdog", &wd, "--progress", "0.05", "--max-time", "20"],
        &flags,
    ]
    .concat();
    let mut plant = ns.start("plant", &plant_args);
    plant.wait_progress(0.3);
    let moving = commands(&log).last().copied().unwrap();
    assert!(moving.1 > 0.0, "driving before the kill: {moving:?}");
    ctl.kill();
    let killed = unix_now();
    let zero = zero_after(&log, killed, Duration::from_secs(3));
    plant.terminate();
    robot.terminate();
    let zero = zero.expect("no zero twist after the controller died");
    let s = read_json(&summary);
    println!(
        "controller killed: zero twist after {:.0} ms (watchdog {:.0} ms)",
        (zero - killed) * 1e3,
        watchdog * 1e3
    );
    // The watchdog counts from the last command applied (before the kill), checked at
    // every 10 ms tick; the twist is published in the same tick.
    assert!(
        zero - killed <= watchdog + 0.05,
        "zero twist {:.3} s after the kill",
        zero - killed
    );
    assert!(s["watchdog_stops"].as_u64().unwrap() >= 1, "{s}");
    assert_eq!(s["finish"], "stopped", "SIGTERM ends the run: {s}");
    let last = commands(&log).last().copied().unwrap();
    assert_eq!((last.1, last.2), (0.0, 0.0), "stopped at the end");
}

#[test]
fn sigterm_mid_run_stops_the_robot_commanded_by_twist_stamped() {
    let _rt = realtime();
    let Some(ns) = namespace("term") else { return };
    let dir = scratch("ros2_term");
    let log = dir.join("cmds.csv");
    let flags = ["--path", "turn90", "--rtt", "none"];
    // Both ends speak geometry_msgs/TwistStamped, as Jazzy's Nav2 does.
    let mut robot = logging_ana2(&ns, &log, &["--cmd-stamped"]);
    let (_ctl, to) = controller(&ns, &flags);
    let to_s = to.to_string();
    let plant_args = [
        &[
            "--ros2",
            "--cmd-stamped",
            "--controller",
            &to_s,
            "--progress",
            "0.05",
        ][..],
        &flags,
    ]
    .concat();
    let mut plant = ns.start("plant", &plant_args);
    plant.wait_progress(0.3);
    let signalled = unix_now();
    let status = plant.terminate();
    let zero = zero_after(&log, signalled, Duration::from_secs(2));
    robot.terminate();
    assert!(status.success(), "plant after SIGTERM: {status}");
    let zero = zero.expect("no zero twist after SIGTERM");
    println!(
        "SIGTERM: zero twist after {:.0} ms",
        (zero - signalled) * 1e3
    );
    assert!(zero - signalled < 0.2, "{:.3} s", zero - signalled);
}

#[test]
fn stale_odometry_stops_the_robot_and_is_counted() {
    let _rt = realtime();
    let Some(ns) = namespace("stale") else { return };
    let dir = scratch("ros2_stale");
    let log = dir.join("twists.csv");
    let stopped_file = dir.join("odom_stopped");
    let stopped_s = stopped_file.display().to_string();
    let Some(mut robot) = foreign_robot(
        &ns,
        &log,
        &[
            "--duration",
            "20",
            "--stop-odom-after",
            "2.0",
            "--odom-stopped-file",
            &stopped_s,
        ],
    ) else {
        return;
    };
    let flags = ["--path", "turn90", "--rtt", "none"];
    let (_ctl, ctl) = controller(&ns, &flags);
    let max_age = 0.3;
    let s = run_plant(
        &ns,
        ctl,
        &dir,
        &[
            &flags[..],
            &["--odom-max-age", &max_age.to_string(), "--max-time", "4"],
        ]
        .concat(),
    );
    robot.terminate();
    let stopped: f64 = std::fs::read_to_string(&stopped_file)
        .expect("the robot stopped its odometry")
        .trim()
        .parse()
        .unwrap();
    assert_eq!(s["robot_stops"]["stale_odometry"], 1, "{s}");
    assert_eq!(s["reached_goal"], false, "{s}");
    let got = commands(&log);
    let zero = got
        .iter()
        .find(|c| c.0 >= stopped && c.1 == 0.0 && c.2 == 0.0)
        .expect("a zero twist after the odometry stopped");
    println!(
        "odometry stopped: zero twist after {:.0} ms (max age {:.0} ms)",
        (zero.0 - stopped) * 1e3,
        max_age * 1e3
    );
    assert!(
        zero.0 - stopped <= max_age + 0.1,
        "{:.3} s",
        zero.0 - stopped
    );
    // Held stopped from then on, whatever the controller asked.
    let after: Vec<_> = got.iter().filter(|c| c.0 > zero.0).collect();
    assert!(after.iter().all(|c| c.1 == 0.0 && c.2 == 0.0), "{after:?}");
}

#[test]
fn the_loop_runs_across_real_links_in_three_namespaces_keyed() {
    let _rt = realtime();
    if let Some(why) = netns::unavailable() {
        skip_or_fail(&why);
        return;
    }
    let dir = scratch("ros2_links");
    let name = format!("il{}", std::process::id() % 100_000);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/ros2-links.sh");
    // The binaries of this test build (`bin` builds them).
    let bin_dir = bin("plant").parent().unwrap().to_path_buf();
    let out = std::process::Command::new("bash")
        .arg(&script)
        .args(["run", &name])
        .arg(&dir)
        .args(["--path", "turn90", "--seed", "3"])
        .env("ISPACE_BIN", &bin_dir)
        .env_remove("CARGO")
        .output()
        .expect("running scripts/ros2-links.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Each namespace holds its loopback and its own veth ends, nothing else.
    for (ns, ifs) in [
        ("plant", vec!["lo", "p0"]),
        ("proxy", vec!["lo", "x0", "x1"]),
        ("ctl", vec!["lo", "c0"]),
    ] {
        let want: Vec<String> = ifs
            .iter()
            .map(|i| match *i {
                "lo" => "lo".to_string(),
                i => format!("{name}-{i}"),
            })
            .collect();
        let line = format!("ns {name}-{ns}: {} ", want.join(" "));
        assert!(
            stdout.lines().any(|l| l == line.trim_end() || l == line),
            "{line:?} in\n{stdout}"
        );
    }
    // Torn down.
    let left = std::process::Command::new("ip")
        .args(["netns", "list"])
        .output()
        .unwrap();
    assert!(
        !String::from_utf8_lossy(&left.stdout).contains(&name),
        "namespaces left behind"
    );
    let s = read_json(&dir.join("plant.json"));
    assert_eq!(s["reached_goal"], true, "{s}");
    assert!(
        s["scenario"]["key_file"].is_string(),
        "keyed: {}",
        s["scenario"]
    );
    assert_eq!(s["dropped_malformed"], 0, "{s}");
    println!(
        "across real links: J {:.4}, RTT p50 {:.0} ms, {} commands applied",
        s["j"].as_f64().unwrap(),
        s["rtt_p50_s"].as_f64().unwrap() * 1e3,
        s["commands_applied"]
    );
}

#[test]
fn bad_ros_2_settings_are_one_error_line() {
    // Checked before any DDS participant exists (no namespace needed).
    for (args, want) in [
        (
            &["--ros2", "--odom-max-age", "0"][..],
            "--odom-max-age 0: expected a positive number of seconds",
        ),
        (
            &["--ros2", "--namespace", "a b"][..],
            "--namespace a b: not a ROS 2 name",
        ),
        (
            &["--ros2", "--cmd-topic", "cmd-vel"][..],
            "--cmd-topic cmd-vel: not a ROS 2 name",
        ),
        (
            &["--ros2", "--fleet", "2"][..],
            "--ros2: not available with --fleet",
        ),
    ] {
        let args = [&["--controller", "127.0.0.1:9"][..], args].concat();
        let line = config_error_line("plant", &args);
        assert!(line.contains(want), "{args:?}: {line}");
    }
    let line = config_error_line("ispace", &["robot", "--path", "turn90"]);
    assert!(line.contains("--ros2"), "{line}");
}

/// `--ros-discovery-range localhost` (docs/ROS2.md): a robot on another host (a namespace
/// joined by a veth link, multicast routed over it) drives a plant of the default range,
/// but a plant of the localhost range never discovers it (no odometry), while it still
/// finds a robot on its own host.
#[test]
fn the_localhost_discovery_range_keeps_the_node_to_its_host() {
    let _rt = realtime();
    let Some(here) = namespace("range_here") else {
        return;
    };
    let there = NetNs::new("range_there").expect("network namespace");
    let tag = std::process::id() % 100_000;
    let (a, b) = (format!("rh{tag}"), format!("rt{tag}"));
    here.veth(&a, "10.77.0.2/24", &there, &b, "10.77.0.1/24")
        .expect("veth link");
    for (ns, dev) in [(&here, &a), (&there, &b)] {
        ns.exec_ip(&["route", "replace", "224.0.0.0/4", "dev", dev])
            .expect("multicast route");
    }
    let dir = scratch("ros2_range");
    let flags = ["--path", "turn90", "--rtt", "none"];
    let (_ctl, to) = controller(&here, &flags);
    let to_s = to.to_string();
    // The plant's first odometry within 5 s, then a second of the run.
    let plant = |range: &str, name: &str| {
        let sum = dir.join(format!("{name}.json"));
        let sum_s = sum.display().to_string();
        let args = [
            &["--ros2", "--controller", &to_s, "--summary-json", &sum_s][..],
            &["--ros-discovery-range", range, "--odom-wait", "5"],
            &["--max-time", "1"],
            &flags,
        ]
        .concat();
        let out = here
            .command(&bin("plant"), &args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output()
            .expect("running plant");
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        (sum.exists().then(|| read_json(&sum)), err)
    };
    let robot_args = ["robot", "--ros2", "--path", "turn90"];
    let mut robot = there.start("ispace", &robot_args);
    let (subnet, e) = plant("subnet", "subnet");
    let subnet = subnet.unwrap_or_else(|| panic!("the subnet range: {e}"));
    let (localhost, e) = plant("localhost", "localhost");
    robot.terminate();
    let mut local_robot = here.start("ispace", &robot_args);
    let (same_host, e2) = plant("localhost", "same_host");
    local_robot.terminate();
    let odom = |s: &Value| s["ros2"]["odometry_received"].as_u64().unwrap_or(0);
    println!(
        "robot on another host: subnet range {} odometry readings; localhost range: {}; \
         robot on the same host, localhost range: {} readings",
        odom(&subnet),
        match &localhost {
            Some(s) => format!("{} readings", odom(s)),
            None => e.lines().last().unwrap_or("").to_string(),
        },
        same_host.as_ref().map_or(0, odom)
    );
    assert!(
        odom(&subnet) > 10,
        "across the link, subnet range: {subnet}"
    );
    // (It may write its summary as it gives up: no reading in it.)
    assert_eq!(
        localhost.as_ref().map_or(0, odom),
        0,
        "localhost range saw the other host's robot"
    );
    assert!(e.contains("no odometry"), "{e}");
    let same_host = same_host.unwrap_or_else(|| panic!("same host, localhost range: {e2}"));
    assert!(
        odom(&same_host) > 10,
        "same host, localhost range: {same_host}"
    );
}
