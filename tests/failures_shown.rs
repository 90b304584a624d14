//! A run that misses its goal says so: a warning before it when the settings make it
//! likely, the reason and the figures after it, `"completed": false` and the `reason` in
//! every summary, and exit code 3 (README, "Reading the result"). One test per mistake a
//! newcomer makes: a trace in milliseconds, `--extra-delay 350`, a short `--max-time`, and a
//! key on one end only.

use ispace_integration::{bin, read_json, run_bin, scratch};
use serde_json::Value;
use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Stdio};

/// `ispace CMD ARGS --out DIR --quiet`: exit code, stdout, stderr and summary.json.
fn ispace(cmd: &str, dir: &Path, args: &[&str]) -> (Option<i32>, String, String, Value) {
    let out = Command::new(bin("ispace"))
        .arg(cmd)
        .args(args)
        .arg("--out")
        .arg(dir)
        .arg("--quiet")
        .env_remove("CARGO")
        .output()
        .expect("running ispace");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        read_json(&dir.join("summary.json")),
    )
}

/// What every missed run shares: exit 3, the figures printed and marked, the summary's keys
/// kept and `completed`/`reason` added.
fn assert_missed(code: Option<i32>, stdout: &str, stderr: &str, s: &Value, reason: &str) {
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains("ispace: goal not reached: "),
        "no reason line: {stderr}"
    );
    assert!(stdout.contains("NOT REACHED"), "{stdout}");
    assert!(stdout.contains("lower is better"), "{stdout}");
    assert_eq!(s["completed"], false, "{s}");
    assert_eq!(s["reason"], reason, "{s}");
    assert_eq!(s["reached_goal"], false, "{s}");
    for k in ["j", "j1", "j2", "samples", "commands_applied", "rtt_mean_s"] {
        assert!(s.get(k).is_some(), "summary lost {k}: {s}");
    }
}

#[test]
fn a_trace_in_milliseconds_is_warned_about_and_the_run_exits_3() {
    let dir = scratch("failures_ms_trace");
    let trace = dir.join("ms.txt");
    std::fs::write(&trace, "100\n120\n110\n").unwrap();
    let law = format!("trace:{}", trace.display());
    let (code, out, err, s) = ispace("sim", &dir.join("o"), &["--rtt", &law]);
    assert!(
        err.contains("its values have a median of 110 s: are they milliseconds?"),
        "{err}"
    );
    assert!(err.contains("longer than the plant's watchdog"), "{err}");
    assert!(err.contains("no command applied in 300 s"), "{err}");
    assert_missed(code, &out, &err, &s, "no_command");
}

#[test]
fn an_extra_delay_of_350_s_is_warned_about_and_the_run_exits_3() {
    let dir = scratch("failures_extra_delay");
    let (code, out, err, s) = ispace("sim", &dir, &["--extra-delay", "350"]);
    assert!(
        err.contains("--extra-delay 350 is 350 s: milliseconds? Write 350ms or 0.35"),
        "{err}"
    );
    assert_missed(code, &out, &err, &s, "no_command");
    // The same delay in milliseconds completes, silent and exit 0.
    let (code, out, err, s) = ispace("sim", &dir, &["--extra-delay", "350ms"]);
    assert_eq!(
        (code, &s["completed"], &s["reason"]),
        (Some(0), &true.into(), &"goal".into()),
        "{err}"
    );
    assert!(!err.contains("WARN"), "{err}");
    assert!(out.contains("result         goal reached in"), "{out}");
}

#[test]
fn a_real_run_cut_by_its_time_cap_exits_3_with_its_figures() {
    let dir = scratch("failures_max_time");
    let (code, out, err, s) = ispace("run", &dir, &["--max-time", "5"]);
    assert!(
        err.contains("time cap of 5 s reached before the goal"),
        "{err}"
    );
    assert_missed(code, &out, &err, &s, "time_cap");
    assert!(s["commands_applied"].as_u64().unwrap() > 5, "{s}");
    // The plant's own summary says the same.
    let p = read_json(&dir.join("plant.json"));
    assert_eq!(
        (&p["completed"], &p["reason"]),
        (&false.into(), &"time_cap".into()),
        "{p}"
    );
}

#[test]
fn a_real_run_warns_through_the_proxy_and_names_the_delay_it_never_saw() {
    let dir = scratch("failures_real_extra_delay");
    let (code, out, err, s) = ispace("run", &dir, &["--extra-delay", "350", "--max-time", "3"]);
    // The proxy holds the law: its warning reaches the terminal before the run.
    assert!(
        err.contains("--extra-delay 350 is 350 s: milliseconds? Write 350ms or 0.35"),
        "{err}"
    );
    // Every sample sent (one a tick in the default periodic loop) is still held at the end.
    let held: u64 = err
        .split(" in flight at shutdown")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(held > 100, "{held} held: {err}");
    assert_missed(code, &out, &err, &s, "no_command");
}

#[test]
fn a_key_on_the_controller_only_is_named_at_both_ends() {
    let dir = scratch("failures_key_mismatch");
    let key = dir.join("k.key");
    std::fs::write(&key, "0123456789abcdef0123456789abcdef\n").unwrap();
    let mut ctrl = Command::new(bin("controller"))
        .args(["--listen", "127.0.0.1:0", "--key-file"])
        .arg(&key)
        .env_remove("CARGO")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning controller");
    let mut lines = std::io::BufReader::new(ctrl.stdout.take().unwrap()).lines();
    let addr = lines
        .by_ref()
        .find_map(|l| Some(l.ok()?.strip_prefix("listening on ")?.trim().to_string()))
        .expect("controller address");
    std::thread::spawn(move || for _ in lines {});
    let plant = run_bin(
        "plant",
        &[
            "--controller",
            &addr,
            "--bind",
            "127.0.0.1:0",
            "--max-time",
            "4",
        ],
    );
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(ctrl.id() as libc::pid_t, libc::SIGTERM) };
    let c = ctrl.wait_with_output().expect("controller exit");
    let plant_err = String::from_utf8_lossy(&plant.stderr);
    assert_eq!(plant.status.code(), Some(3), "{plant_err}");
    assert!(
        plant_err.contains("plant: goal not reached: no command applied")
            && plant_err.contains("with the same key"),
        "{plant_err}"
    );
    let ctrl_err = String::from_utf8_lossy(&c.stderr);
    assert!(c.status.success(), "{ctrl_err}");
    assert_eq!(
        ctrl_err
            .matches("was dropped as unauthenticated: is the key the same at both ends?")
            .count(),
        1,
        "warned once: {ctrl_err}"
    );
}
