//! Clean failure: bad CLI values, unreadable or malformed path, robot, histogram,
//! trace and key files, and a port in use each give ONE clear stderr line and exit code 2,
//! on every binary; SIGINT makes each running process flush and write its summary, and
//! the plant ends stopped.

use ispace_integration::{config_error_line, controller, plant, proxy, read_json, scratch};
use std::net::UdpSocket;
use std::time::Duration;

fn expect_config_error(bin: &str, args: &[&str], mention: &str) {
    let line = config_error_line(bin, args);
    assert!(
        line.contains(mention),
        "{bin} {args:?}: '{line}' does not name '{mention}'"
    );
}

#[test]
fn every_bad_input_is_one_line_and_exit_code_2() {
    let dir = scratch("reliability_failures");
    let w = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let bad_path = w("bad_path.toml", "[[segment]]\nkind = \"spiral\"\n");
    let bad_robot = w("bad_robot.toml", "mass = \"heavy\"\n[[[\n");
    let bad_hist = w("bad_hist.csv", "lo_s,hi_s,weight\n0.3,0.2,1\n");
    let bad_trace = w("bad_trace.txt", "0.1\nbanana\n");
    let short_key = w("short.key", "abc\n");
    let hist = format!("hist:{bad_hist}");
    let trace = format!("trace:{bad_trace}");
    let c = ["--controller", "127.0.0.1:9"];
    let with =
        |extra: &[&str]| -> Vec<String> { c.iter().chain(extra).map(|x| x.to_string()).collect() };
    let up = ["--listen", "127.0.0.1:0", "--upstream", "127.0.0.1:9"];
    let px = |extra: Vec<String>| -> Vec<String> {
        let mut v: Vec<String> = up.iter().map(|s| s.to_string()).collect();
        v.extend(extra);
        v
    };
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let cases: Vec<(&str, Vec<String>, &str)> = vec![
        // Bad CLI values.
        (
            "plant",
            (with(&["--period", "abc"])),
            "invalid value 'abc' for '--period <PERIOD>': invalid float literal",
        ),
        (
            "plant",
            (with(&["--period", "-1"])),
            "scenario: --period (plant.period): -1 must be in (0, 1] s",
        ),
        (
            "plant",
            (with(&["--watchdog", "0"])),
            "scenario: --watchdog (plant.watchdog): 0 must be a positive number",
        ),
        (
            "plant",
            (with(&["--weights", "1"])),
            "'--weights <WEIGHTS>': expected two non-negative numbers w1,w2",
        ),
        (
            "plant",
            s(&["--controller", "no-such-host.invalid:1"]),
            "--controller",
        ),
        (
            "controller",
            s(&["--max-sessions", "0"]),
            "scenario: --max-sessions (controller.max_sessions): must be at least 1",
        ),
        (
            "controller",
            s(&["--epsilon", "x"]),
            "invalid value 'x' for '--epsilon <EPSILON>'",
        ),
        (
            "netem-proxy",
            px(s(&["--loss", "2"])),
            "scenario: --loss/--loss-up (network.up.loss): 2 must be a probability in [0, 1]",
        ),
        (
            "netem-proxy",
            px(s(&["--loss", "-1"])),
            "scenario: --loss/--loss-up (network.up.loss): -1 must be a probability in [0, 1]",
        ),
        (
            "netem-proxy",
            px(s(&["--gilbert", "0.1"])),
            "invalid gilbert model '0.1': expected 2 to 4 comma-separated values",
        ),
        (
            "netem-proxy",
            px(s(&["--reorder", "sometimes"])),
            "'--reorder <REORDER>': `sometimes` (expected on or off)",
        ),
        (
            "netem-proxy",
            px(s(&["--rate", "0"])),
            "scenario: --rate/--rate-up (network.up.rate.bytes_per_s): 0 must be positive",
        ),
        (
            "netem-proxy",
            px(s(&["--rate", "-5"])),
            "scenario: --rate/--rate-up (network.up.rate.bytes_per_s): -5 must be positive",
        ),
        (
            "ispace",
            s(&["run", "--period", "0"]),
            "scenario: --period (plant.period): 0 must be in (0, 1] s",
        ),
        (
            "ispace",
            s(&["run", "--rtt", "gauss:1"]),
            "invalid rtt spec 'gauss:1': unknown kind",
        ),
        // Unreadable and malformed files.
        (
            "plant",
            (with(&["--path", "/nonexistent/p.toml"])),
            "/nonexistent/p.toml",
        ),
        ("controller", s(&["--path", &bad_path]), "bad_path.toml"),
        (
            "plant",
            (with(&["--robot", "/nonexistent/r.toml"])),
            "/nonexistent/r.toml",
        ),
        ("plant", (with(&["--robot", &bad_robot])), "bad_robot.toml"),
        (
            "netem-proxy",
            px(s(&["--rtt", "hist:/nonexistent/h.csv"])),
            "/nonexistent/h.csv",
        ),
        ("netem-proxy", px(s(&["--rtt", &hist])), "bad_hist.csv"),
        (
            "netem-proxy",
            px(s(&["--rtt", "trace:/nonexistent/t.txt"])),
            "/nonexistent/t.txt",
        ),
        ("netem-proxy", px(s(&["--rtt", &trace])), "bad_trace.txt"),
        ("ispace", s(&["run", "--rtt", &trace]), "bad_trace.txt"),
        (
            "plant",
            (with(&["--key-file", "/nonexistent/k"])),
            "/nonexistent/k",
        ),
        ("controller", s(&["--key-file", &short_key]), "short.key"),
    ];
    for (bin, args, mention) in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        expect_config_error(bin, &a, mention);
    }
    println!("{} bad inputs: one line, exit code 2", cases.len());
}

#[test]
fn a_port_in_use_is_one_line_and_exit_code_2() {
    let held = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = held.local_addr().unwrap().to_string();
    expect_config_error("controller", &["--listen", &addr], &addr);
    expect_config_error(
        "plant",
        &["--controller", "127.0.0.1:9", "--bind", &addr],
        &addr,
    );
    expect_config_error(
        "netem-proxy",
        &["--listen", &addr, "--upstream", "127.0.0.1:9"],
        &addr,
    );
}

#[test]
fn sigint_flushes_and_writes_summaries_and_the_plant_ends_stopped() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_sigint");
    let f = |n: &str| dir.join(n).display().to_string();
    let (mut ctrl, ctrl_addr) = controller("127.0.0.1:0", &["--report-json", &f("c.json")]);
    let (mut proxy, proxy_addr) = proxy(
        "127.0.0.1:0",
        &ctrl_addr.to_string(),
        &["--rtt", "const:0.02", "--report-json", &f("p.json")],
    );
    let mut plant = plant(
        &proxy_addr.to_string(),
        "127.0.0.1:0",
        &[
            "--csv",
            &f("t.csv"),
            "--summary-json",
            &f("s.json"),
            "--progress",
            "0.05",
        ],
    );
    // Wait until the robot is moving.
    plant.wait_progress(0.2);
    for p in [&plant, &proxy, &ctrl] {
        p.signal("INT");
        std::thread::sleep(Duration::from_millis(100));
    }
    for p in [&mut plant, &mut proxy, &mut ctrl] {
        assert!(p.wait_exit(Duration::from_secs(10)).success());
    }
    let s = read_json(&dir.join("s.json"));
    assert_eq!(s["finish"], "stopped", "{s}");
    assert_eq!(s["reached_goal"], false);
    assert!(s["samples"].as_u64().unwrap() > 10, "{s}");
    // The CSV is complete (flushed): it runs to the end of the run and then logs the
    // stopped robot coasting to rest, so its last row is at or after J2 and at rest.
    let csv = std::fs::read_to_string(dir.join("t.csv")).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|f| f.parse().unwrap_or(f64::NAN))
        .collect();
    let (last_t, last_v) = (last[0], last[4]);
    let j2 = s["j2"].as_f64().unwrap();
    assert!(
        last_t >= j2 - 0.05 && last_t <= j2 + common::plant_core::SETTLE_MAX + 0.05,
        "{last_t} vs {s}"
    );
    assert!(
        last_v.abs() < 1e-3,
        "the log ends with the robot moving at {last_v} m/s"
    );
    let c = read_json(&dir.join("c.json"));
    assert!(c["counters"]["replies"].as_u64().unwrap() > 10, "{c}");
    let p = read_json(&dir.join("p.json"));
    assert!(p["up"]["forwarded"].as_u64().unwrap() > 10, "{p}");
}
