//! `run.mcap` (docs/RECORDING.md) read back: by the `recording` crate's reader (the `mcap`
//! crate), against the run's own summary and trajectory CSV, and by Python's `mcap` and
//! `mcap-ros2-support`, which decode every ros2msg channel with code we did not write.

use ispace_integration::{ispace_run, ispace_sim, python, scratch, skip_or_fail};
use recording::msgs::PoseStamped;
use recording::read::{read, Recording};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn count(r: &Recording, topic: &str) -> u64 {
    r.on(topic).count() as u64
}

fn u(s: &Value, k: &str) -> u64 {
    s[k].as_u64().unwrap_or_else(|| panic!("{k} in {s}"))
}

/// What every recording holds: the summary section's counts are the messages read, each
/// ros2msg, the scenario is in it, and the ground-truth poses and twists are the CSV's
/// rows, each equal to its row; the odometry is at every tenth row (the default layout).
fn check_common(dir: &Path, s: &Value) -> Recording {
    check_layout(dir, s, 1, 10)
}

/// [`check_common`] for a recording of the ground truth at every `every`-th row and its
/// odometry at every `odom_every`-th (0: none).
fn check_layout(dir: &Path, s: &Value, every: usize, odom_every: usize) -> Recording {
    let r = read(&dir.join("run.mcap")).unwrap();
    assert_eq!(r.profile, "ros2");
    let mut read_counts = std::collections::BTreeMap::new();
    for m in &r.messages {
        *read_counts.entry(m.topic.clone()).or_insert(0u64) += 1;
        assert!(m.kind.is_some(), "unknown topic {}", m.topic);
    }
    assert_eq!(
        read_counts, r.summary_counts,
        "summary section vs messages read"
    );
    // summary.json's recording section counts the same messages.
    let reported: std::collections::BTreeMap<String, u64> =
        serde_json::from_value(s["recording"]["messages"].clone()).unwrap();
    assert_eq!(reported, read_counts);
    assert!(r.metadata["scenario"]["toml"].contains("[network"));
    assert!(r.attachments.contains_key("scenario.toml"));
    // Log times never go back.
    assert!(
        r.messages
            .windows(2)
            .all(|w| w[0].log_time <= w[1].log_time),
        "log times not monotonic"
    );
    // A decoded pose equals its CSV row (the CSV has 6 decimals).
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let poses: Vec<PoseStamped> = r
        .on("/plant_1/ground_truth/pose")
        .map(|m| recording::cdr::decode(&m.data).unwrap())
        .collect();
    let twists: Vec<recording::msgs::TwistStamped> = r
        .on("/plant_1/ground_truth/twist")
        .map(|m| recording::cdr::decode(&m.data).unwrap())
        .collect();
    let recorded = rows.len().div_ceil(every);
    assert_eq!(poses.len(), recorded);
    assert_eq!(twists.len(), recorded);
    assert_eq!(count(&r, "/tf"), recorded as u64);
    let odom = match odom_every {
        0 => 0,
        n => rows.len().div_ceil(n),
    };
    assert_eq!(count(&r, "/plant_1/ground_truth/odom"), odom as u64);
    // The odometry's covariances are said once, in its channel's metadata.
    if odom > 0 {
        assert!(
            r.channel_metadata["/plant_1/ground_truth/odom"]["covariance"].starts_with("zero"),
            "{:?}",
            r.channel_metadata
        );
    }
    assert_eq!(count(&r, "/plant_1/cost"), rows.len() as u64);
    for i in [0, recorded / 2, recorded - 1] {
        let k = i * every;
        let (p, row) = (&poses[i].pose, &rows[k]);
        let w = &twists[i].twist;
        assert!(
            (w.linear.x - row[4]).abs() < 1e-6 && (w.angular.z - row[5]).abs() < 1e-6,
            "row {k}: {w:?} vs {row:?}"
        );
        assert!(
            (p.position.x - row[1]).abs() < 1e-6,
            "row {k}: {p:?} vs {row:?}"
        );
        assert!(
            (p.position.y - row[2]).abs() < 1e-6,
            "row {k}: {p:?} vs {row:?}"
        );
        let dphi = (p.orientation.yaw() - row[3] + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(dphi.abs() < 1e-5, "row {k}: {p:?} vs {row:?}");
    }
    // The counts the summary gives.
    assert_eq!(count(&r, "/plant_1/measured/pose"), u(s, "samples"));
    assert_eq!(
        count(&r, "/plant_1/command/applied"),
        u(s, "commands_applied")
    );
    assert_eq!(
        count(&r, "/plant_1/command/twist"),
        u(s, "commands_applied")
    );
    assert_eq!(count(&r, "/plant_1/path"), 1);
    // The cost stops at the end of the run: while the robot coasts to rest after it, the
    // cost messages repeat the summary's, so the last one is summary.json's J1, J2 and J.
    let costs: Vec<recording::msgs::Cost> = r
        .on("/plant_1/cost")
        .map(|m| recording::cdr::decode(&m.data).unwrap())
        .collect();
    let last = costs.last().expect("cost messages");
    let f = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{k} in {s}"));
    // To the last few ulps: serde_json reads a float without `float_roundtrip`, which can
    // round the summary's last digit (the file holds the same value).
    let near = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * b.abs();
    assert!(
        near(last.j1, f("j1")) && near(last.j2, f("j2")) && near(last.j, f("j")),
        "{last:?} against {} {} {}",
        f("j1"),
        f("j2"),
        f("j")
    );
    assert!(
        costs
            .iter()
            .all(|c| c.j2 <= f("j2") * (1.0 + 4.0 * f64::EPSILON)),
        "a cost message after the end of the run"
    );
    r
}

/// Python's readers decode every message; their counts are ours.
fn check_python(dir: &Path, r: &Recording) {
    let py = match python::python() {
        Ok(p) => p,
        Err(e) => return skip_or_fail(&format!("no Python venv: {e}")),
    };
    let out = Command::new(py)
        .arg(python::scripts().join("read_mcap.py"))
        .arg(dir.join("run.mcap"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_mcap.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let counts: std::collections::BTreeMap<String, u64> =
        serde_json::from_value(v["counts"].clone()).unwrap();
    assert_eq!(counts, r.summary_counts, "{v}");
    assert_eq!(v["profile"], "ros2");
    assert_eq!(v["monotonic_per_topic"], true);
    assert_eq!(v["scenario_in_metadata"], true);
    assert_eq!(
        v["schemas"]["/plant_1/ground_truth/odom"],
        "nav_msgs/Odometry"
    );
    assert!(
        v["channel_metadata"]["/plant_1/ground_truth/odom"]["covariance"]
            .as_str()
            .is_some_and(|c| c.starts_with("zero")),
        "{v}"
    );
    assert_eq!(
        v["schemas"]["/plant_1/ground_truth/twist"],
        "geometry_msgs/TwistStamped"
    );
    assert_eq!(
        v["first"]["/plant_1/ground_truth/twist"]["frame"],
        "plant_1/base_link"
    );
    assert_eq!(v["first"]["/tf"]["child"], "plant_1/base_link");
    assert!(u(&v["first"]["/plant_1/path"], "poses") > 10, "{v}");
}

#[test]
fn a_virtual_time_run_records_every_channel_and_reads_back() {
    let dir = scratch("recording_sim");
    let s = ispace_sim(
        &dir,
        &[
            "--path",
            "turn90",
            "--extra-delay",
            "0.1",
            "--loss",
            "0.05",
            "--seed",
            "3",
        ],
    );
    let r = check_common(&dir, &s);
    // Every sample reaches the controller's GSM but those the network lost.
    let up_lost = s["network"]["up"]["dropped"]
        .as_object()
        .map_or(0, |m| m.values().map(|v| v.as_u64().unwrap()).sum());
    let decided = u(&s["controller"], "replies");
    assert_eq!(count(&r, "/plant_1/gsm/state"), decided);
    assert_eq!(count(&r, "/plant_1/gsm/predicted_pose"), decided);
    // In the periodic loop (the default) the controller drops a sample the network
    // reordered behind a newer one (`stale`), and a round trip of samples (about 0.34 s of
    // them here) is still on its way when the run ends.
    let stale = s["controller"]["drops"]["stale"].as_u64().unwrap_or(0);
    assert!(decided + stale + up_lost + 40 >= u(&s, "samples"), "{s}");
    // Each delivered datagram once, sent before it arrived, its delay applied by the
    // network's core.
    let packets: Vec<recording::msgs::Packet> = r
        .on("/plant_1/network/packets")
        .map(|m| recording::cdr::decode(&m.data).unwrap())
        .collect();
    let up = packets.iter().filter(|p| p.direction == 0).count() as u64;
    assert_eq!(up, u(&s["controller"], "received"));
    assert!(packets.iter().all(|p| p.delay >= 0.0));
    for m in r.on("/plant_1/network/packets") {
        assert!(m.publish_time <= m.log_time);
    }
    assert!(count(&r, "/plant_1/network/applied_delay") >= packets.len() as u64);
    check_python(&dir, &r);
}

/// `--ground-truth-every` and `--odom-every` thin the ground truth out; the cost stays at
/// every row, and the standard readers read the file.
#[test]
fn a_virtual_time_run_records_the_ground_truth_at_the_rate_asked() {
    let dir = scratch("recording_sim_layout");
    let s = ispace_sim(
        &dir,
        &[
            "--path",
            "turn90",
            "--extra-delay",
            "0.1",
            "--loss",
            "0.05",
            "--seed",
            "3",
            "--ground-truth-every",
            "4",
            "--odom-every",
            "0",
        ],
    );
    let r = check_layout(&dir, &s, 4, 0);
    let py = match python::python() {
        Ok(p) => p,
        Err(e) => return skip_or_fail(&format!("no Python venv: {e}")),
    };
    let out = Command::new(py)
        .arg(python::scripts().join("read_mcap.py"))
        .arg(dir.join("run.mcap"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_mcap.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let counts: std::collections::BTreeMap<String, u64> =
        serde_json::from_value(v["counts"].clone()).unwrap();
    assert_eq!(counts, r.summary_counts, "{v}");
}

#[test]
fn a_real_run_merges_its_processes_recordings() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("recording_run");
    let s = ispace_run(&dir, &["--path", "turn90"]);
    let r = check_common(&dir, &s);
    assert_eq!(
        count(&r, "/plant_1/gsm/state"),
        u(&s["controller"]["counters"], "replies")
    );
    // Both ends of every delivered datagram were joined: publish = send, log = arrival.
    let joined = u(&s["recording"], "packets_joined");
    assert_eq!(count(&r, "/plant_1/network/packets"), joined);
    assert_eq!(u(&s["recording"], "packets_received_only"), 0);
    assert!(joined >= 2 * u(&s, "commands_applied"), "{s}");
    for m in r.on("/plant_1/network/packets") {
        let p: recording::msgs::Packet = recording::cdr::decode(&m.data).unwrap();
        assert!(m.publish_time <= m.log_time, "{p:?}");
        // The default builtin iSpace law delays every uplink datagram.
        if p.direction == 0 {
            assert!(p.delay > 0.05, "{p:?}");
        }
    }
    // The proxy's applied delays, put on the run's time line: one per line it recorded,
    // and each uplink packet's measured delay is its applied delay plus a loopback hop.
    let lines = std::fs::read_to_string(dir.join("proxy_delays.csv"))
        .unwrap()
        .lines()
        .count() as u64
        - 1;
    assert_eq!(count(&r, "/plant_1/network/applied_delay"), lines);
    let applied: Vec<(u64, recording::msgs::AppliedDelay)> = r
        .on("/plant_1/network/applied_delay")
        .map(|m| (m.log_time, recording::cdr::decode(&m.data).unwrap()))
        .filter(|(_, d): &(u64, recording::msgs::AppliedDelay)| d.direction == 0)
        .collect();
    let up: Vec<(u64, recording::msgs::Packet)> = r
        .on("/plant_1/network/packets")
        .map(|m| (m.publish_time, recording::cdr::decode(&m.data).unwrap()))
        .filter(|(_, p): &(u64, recording::msgs::Packet)| p.direction == 0)
        .collect();
    let mut gaps: Vec<f64> = up
        .iter()
        .zip(&applied)
        .map(|((_, p), (_, d))| p.delay - d.delay)
        .collect();
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    assert!(
        (0.0..0.002).contains(&median),
        "packet delay - applied delay: {gaps:?}"
    );
    // The proxy's clock is put on the files' time line from the first 20 uplink datagrams
    // (recording::merge); judge the alignment on the others only: each later uplink
    // send is a loopback hop before the proxy's arrival of it.
    let mut later: Vec<i128> = up
        .iter()
        .zip(&applied)
        .skip(20)
        .map(|((send, _), (arrival, _))| *arrival as i128 - *send as i128)
        .collect();
    assert!(later.len() >= 10, "{} later uplink datagrams", later.len());
    later.sort_unstable();
    let median = later[later.len() / 2];
    assert!(
        (-2_000_000..2_000_000).contains(&median),
        "proxy arrival - send, datagrams 21 on: median {median} ns"
    );
    assert!(!dir.join("plant.mcap").exists() && !dir.join("controller.mcap").exists());
    check_python(&dir, &r);
}

#[test]
fn a_live_view_streams_poses_at_the_sampling_rate_during_a_real_run() {
    let _rt = ispace_integration::realtime();
    let py = match python::python() {
        Ok(p) => p,
        Err(e) => return skip_or_fail(&format!("no Python venv: {e}")),
    };
    let dir = scratch("recording_live");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .unwrap()
        .port();
    let addr = format!("127.0.0.1:{port}");
    let mut run = Command::new(ispace_integration::bin("ispace"))
        .args([
            "run", "--path", "turn90", "--quiet", "--live", &addr, "--out",
        ])
        .arg(&dir)
        .env_remove("CARGO")
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // The client connects (retrying until the plant's server is up), subscribes to the
    // ground-truth pose and counts for 2 s of the run.
    let out = Command::new(py)
        .arg(python::scripts().join("live_client.py"))
        .args([addr.as_str(), "/plant_1/ground_truth/pose", "2"])
        .output()
        .unwrap();
    let status = run.wait().unwrap();
    assert!(
        out.status.success(),
        "live_client.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(status.success(), "ispace run --live: {status}");
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["schema"], "geometry_msgs/PoseStamped", "{v}");
    assert_eq!(v["encoding"], "cdr");
    assert_eq!(v["schema_encoding"], "ros2msg");
    assert_eq!(v["cdr"], true);
    // One pose per sampling tick (T = 10 ms): about 200 in 2 s; at least half of them
    // even on a loaded machine, and their log times 10 ms apart on average.
    let n = u(&v, "count");
    assert!(n >= 100, "{v}");
    let span = (u(&v, "last_log_time") - u(&v, "first_log_time")) as f64 * 1e-9;
    let mean = span / (n - 1) as f64;
    assert!((mean - 0.01).abs() < 0.002, "mean spacing {mean} s: {v}");
    let s = ispace_integration::read_json(&dir.join("summary.json"));
    assert_eq!(s["reached_goal"], true, "{s}");
}

#[test]
fn an_unwritable_recording_or_a_fleet_recording_is_one_config_error() {
    let bad = "/nonexistent-dir/run.mcap";
    let line = ispace_integration::config_error_line(
        "plant",
        &["--controller", "127.0.0.1:9", "--mcap", bad],
    );
    assert!(line.contains("--mcap /nonexistent-dir/run.mcap"), "{line}");
    let line = ispace_integration::config_error_line("controller", &["--mcap", bad]);
    assert!(line.contains("--mcap /nonexistent-dir/run.mcap"), "{line}");
    let line = ispace_integration::config_error_line(
        "plant",
        &[
            "--controller",
            "127.0.0.1:9",
            "--fleet",
            "2",
            "--live",
            "127.0.0.1:0",
        ],
    );
    assert!(line.contains("not available with --fleet"), "{line}");
    let line = ispace_integration::config_error_line("ispace", &["sim", "--live", "127.0.0.1:0"]);
    assert!(line.contains("--live 127.0.0.1:0"), "{line}");
}
