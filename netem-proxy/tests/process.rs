//! Runs the real `netem-proxy` binary as an OS process between a UDP client and a UDP echo
//! server of this test, and checks the RTTs the client measures, the SIGTERM shutdown, the
//! report and record files, and the exit code of a bad configuration.

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread;
use std::time::{Duration, Instant};

use common::rtt::{RttModel, RttSpec};

const BIN: &str = env!("CARGO_BIN_EXE_netem-proxy");

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("netem-proxy-it-{}-{name}", std::process::id()))
}

/// Best effort: give the calling test thread `SCHED_FIFO` priority, so that on a busy
/// machine the echo server and the client's receiver timestamp datagrams promptly (the
/// proxy does the same for its own threads).
fn realtime() {
    // SAFETY: plain libc call on the current thread with a valid param.
    unsafe {
        let p = libc::sched_param { sched_priority: 5 };
        let _ = libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &p);
    }
}

/// A UDP echo server on a thread; stops when the flag is set.
fn echo_server() -> (SocketAddr, Arc<AtomicBool>, thread::JoinHandle<()>) {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let addr = s.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let h = thread::spawn(move || {
        realtime();
        let mut buf = [0u8; 2048];
        while !stop2.load(Ordering::Relaxed) {
            if let Ok((n, from)) = s.recv_from(&mut buf) {
                let _ = s.send_to(&buf[..n], from);
            }
        }
    });
    (addr, stop, h)
}

/// Kills the proxy if the test panics before shutting it down.
struct Reaper(Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Start the proxy; returns the child, its listening address, and the channel of its
/// remaining stdout lines.
fn spawn_proxy(args: &[&str]) -> (Reaper, SocketAddr, mpsc::Receiver<String>) {
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn netem-proxy");
    let out = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    let child = Reaper(child);
    let first = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("a 'listening on' line");
    let addr = first
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {first:?}"))
        .parse()
        .unwrap();
    (child, addr, rx)
}

fn sigterm(child: &Child) {
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0, "kill failed");
}

fn wait_with_timeout(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("netem-proxy did not exit within {limit:?}");
        }
        thread::sleep(Duration::from_millis(10));
    }
}

/// Send `N` datagrams (every 2 ms) through a fresh proxy with `builtin:ispace` and seed
/// `SEED`; check everything that does not depend on scheduling luck with hard asserts, and
/// return `Err` when only the timing quality (host preemption) is off.
fn ispace_attempt(attempt: usize) -> Result<(), String> {
    const N: usize = 300;
    const SEED: u64 = 1;
    // Beyond the scheduled RTT, a round trip may spend this long in the client, the proxy
    // (twice) and the echo server before it counts as delayed by the host.
    const SLACK: f64 = 0.005;
    let (echo, stop_echo, echo_h) = echo_server();
    let report = tmp(&format!("report{attempt}.json"));
    let record = tmp(&format!("record{attempt}.csv"));
    let echo_s = echo.to_string();
    let seed_s = SEED.to_string();
    let (mut child, proxy, stdout_rx) = spawn_proxy(&[
        "--listen",
        "127.0.0.1:0",
        "--upstream",
        &echo_s,
        "--rtt",
        "builtin:ispace",
        "--seed",
        &seed_s,
        "--report-json",
        report.to_str().unwrap(),
        "--record",
        record.to_str().unwrap(),
    ]);

    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let rx_sock = client.try_clone().unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let done2 = done.clone();
    let receiver = thread::spawn(move || {
        realtime();
        let mut got: Vec<Option<Instant>> = vec![None; N];
        let mut buf = [0u8; 256];
        let mut count = 0;
        while count < N && !done2.load(Ordering::Relaxed) {
            if let Ok(n) = rx_sock.recv(&mut buf) {
                let t = Instant::now();
                if n >= 4 {
                    let i = u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]) as usize;
                    if i < N && got[i].is_none() {
                        got[i] = Some(t);
                        count += 1;
                    }
                }
            }
        }
        got
    });
    let mut sent = Vec::with_capacity(N);
    for i in 0..N {
        let mut payload = vec![0u8; 64];
        payload[..4].copy_from_slice(&(i as u32).to_le_bytes());
        sent.push(Instant::now());
        client.send_to(&payload, proxy).unwrap();
        thread::sleep(Duration::from_millis(2));
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    while !receiver.is_finished() && Instant::now() < deadline {
        thread::sleep(Duration::from_millis(10));
    }
    done.store(true, Ordering::Relaxed);
    let got = receiver.join().unwrap();

    let rtts: Vec<f64> = got
        .iter()
        .zip(&sent)
        .enumerate()
        .map(|(i, (g, s))| {
            g.unwrap_or_else(|| panic!("datagram {i} never came back"))
                .duration_since(*s)
                .as_secs_f64()
        })
        .collect();

    sigterm(&child.0);
    let status = wait_with_timeout(&mut child.0, Duration::from_secs(10));
    assert!(status.success(), "exit status {status:?}");
    stop_echo.store(true, Ordering::Relaxed);
    echo_h.join().unwrap();

    // Exactly one stdout line.
    let rest: Vec<String> = stdout_rx.try_iter().collect();
    assert!(rest.is_empty(), "extra stdout: {rest:?}");

    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for key in [
        "release_error_s",
        "release_error_up_s",
        "release_error_down_s",
    ] {
        let r = &rep[key];
        let us = |k: &str| r[k].as_f64().unwrap_or(f64::NAN) * 1e6;
        eprintln!(
            "attempt {attempt}: {key}: p50 {:.1} us, p99 {:.1} us, max {:.1} us (realtime {})",
            us("p50"),
            us("p99"),
            us("max"),
            rep["realtime"]
        );
    }
    assert_eq!(rep["rtt_model"], "builtin:ispace");
    assert_eq!(rep["seed"], SEED);
    assert_eq!(rep["up"]["received"], N as u64);
    assert_eq!(rep["up"]["forwarded"], N as u64);
    assert_eq!(rep["down"]["forwarded"], N as u64);
    assert_eq!(rep["flows_created"], 1);
    assert_eq!(rep["release_error_s"]["count"], 2 * N as u64);
    assert_eq!(
        rep["applied_delay_s"]["rtt"]["count"], N as u64,
        "every reply paired"
    );
    assert_eq!(rep["pending_discarded"], 0);

    // What the proxy applied, from its own record: one RTT per uplink datagram, in arrival
    // order (the client's send order).
    let rec = std::fs::read_to_string(&record).unwrap();
    let lines: Vec<&str> = rec.lines().collect();
    assert_eq!(lines[0], "t_s,dir,flow,delay_s,rtt_s");
    assert_eq!(lines.len(), 1 + 2 * N);
    let applied: Vec<f64> = lines[1..]
        .iter()
        .filter(|l| l.split(',').nth(1) == Some("up"))
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .collect();
    assert_eq!(applied.len(), N);
    let _ = std::fs::remove_file(&report);
    let _ = std::fs::remove_file(&record);
    // Hard: the proxy draws the builtin law's sequence for its seed (a model with the same
    // seed gives the same RTTs), its report's mean is its record's, and that mean is the
    // law's (0.2369 s).
    let mut model = RttModel::new(&RttSpec::BuiltinIspace, None, SEED, 0.0).unwrap();
    for (i, a) in applied.iter().enumerate() {
        let m = model.next_rtt();
        assert!(
            (a - m).abs() < 1e-8,
            "datagram {i}: proxy applied {a}, the law draws {m}"
        );
    }
    let applied_mean = applied.iter().sum::<f64>() / N as f64;
    let rep_mean = rep["applied_delay_s"]["rtt"]["mean"].as_f64().unwrap();
    assert!(
        (rep_mean - applied_mean).abs() < 1e-8,
        "report mean {rep_mean} vs the record's {applied_mean}"
    );
    assert!(
        (rep_mean - 0.2369).abs() < 0.002,
        "the proxy's applied RTT mean {rep_mean}, the law's 0.2369 s"
    );

    // The client's round trips against what the proxy applied to each.
    let mean = rtts.iter().sum::<f64>() / N as f64;
    let excess: Vec<f64> = rtts.iter().zip(&applied).map(|(r, e)| r - e).collect();
    let mut sorted = excess.clone();
    sorted.sort_by(f64::total_cmp);
    let clean: Vec<usize> = (0..N).filter(|&i| excess[i] < SLACK).collect();
    let clean_mean = clean.iter().map(|&i| rtts[i]).sum::<f64>() / clean.len().max(1) as f64;
    let clean_excess = clean.iter().map(|&i| excess[i]).sum::<f64>() / clean.len().max(1) as f64;
    eprintln!(
        "attempt {attempt}: client RTT mean {mean:.6} s (the proxy applied {rep_mean:.6} s); \
         excess over the applied RTT: p50 {:.1} us, p90 {:.1} us, max {:.1} us; {} of {N} \
         within {SLACK} s, their mean RTT {clean_mean:.6} s",
        sorted[N / 2] * 1e6,
        sorted[N * 9 / 10] * 1e6,
        sorted[N - 1] * 1e6,
        clean.len()
    );
    // Hard: nothing comes back before the delay the proxy applied to it.
    for (i, &r) in rtts.iter().enumerate() {
        assert!(
            excess[i] > -20e-6,
            "datagram {i} came back early: {r} < {}",
            applied[i]
        );
        assert!(r >= 0.209, "RTT {i} = {r} below the law's support");
    }

    // Timing quality: may be spoiled by host preemption on a shared machine. This VM's
    // stalls put 10-16 % of round trips more than 5 ms late even when idle, and 34-40 % in
    // its worst minutes (CI at 835257a: 198, 185 and 180 of 300 on time, uplink release p50
    // 0.9-1.9 us, p99 97-147 ms), so the test asks for a majority on time; a proxy late by
    // more than 5 ms on most datagrams still fails. Precision itself is measured by `bench
    // release`.
    let mut problems = Vec::new();
    if clean.len() * 2 <= N {
        problems.push(format!(
            "only {} of {N} within {SLACK} s of schedule",
            clean.len()
        ));
    }
    if let Some(&i) = clean.iter().find(|&&i| rtts[i] >= 0.283 + SLACK) {
        problems.push(format!("RTT {i} = {}", rtts[i]));
    }
    if (clean_mean - 0.2369).abs() >= 0.002 {
        problems.push(format!("mean RTT {clean_mean}"));
    }
    if clean_excess >= 0.001 {
        problems.push(format!("mean excess {clean_excess}"));
    }
    if sorted[N / 2] >= 0.002 {
        problems.push(format!("median excess {}", sorted[N / 2]));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems.join("; "))
    }
}

#[test]
fn builtin_ispace_rtts_follow_the_histogram() {
    // Hard checks run in every attempt; the timing-quality checks (a majority of round trips
    // within 5 ms of schedule, mean RTT within 2 ms of 0.2369 s, median excess < 2 ms) must
    // pass in a majority of 3 attempts (the test stops at 2 passes or 2 failures), because
    // a busy shared host can stall any process for tens of milliseconds; a first-success
    // retry would pass a proxy off-schedule two times in three.
    majority_of("proxy timing", 3, ispace_attempt);
}

/// `attempt` (numbered from 1) up to `n` times (`n` odd), passing when a majority passes,
/// stopping once the verdict is known; prints how many ran and passed. (The same rule as
/// `ispace_integration::majority_of`, which this crate does not depend on.)
fn majority_of(what: &str, n: usize, mut attempt: impl FnMut(usize) -> Result<(), String>) {
    let need = n.div_ceil(2);
    let (mut passed, mut failed) = (0, Vec::new());
    for i in 1..=n {
        match attempt(i) {
            Ok(()) => passed += 1,
            Err(e) => {
                eprintln!("{what}: attempt {i} failed: {e}");
                failed.push(format!("attempt {i}: {e}"));
            }
        }
        if passed == need || failed.len() == need {
            break;
        }
    }
    eprintln!(
        "{what}: {passed} of {} attempts passed (a majority of {n} needed)",
        passed + failed.len()
    );
    assert_eq!(
        passed, need,
        "{what}: most of {n} attempts failed: {failed:?}"
    );
}

#[test]
fn bad_hist_file_exits_2_with_one_stderr_line() {
    let out = Command::new(BIN)
        .args([
            "--listen",
            "127.0.0.1:0",
            "--upstream",
            "127.0.0.1:9",
            "--rtt",
            "hist:/nonexistent",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "stderr: {err:?}");
    assert!(err.contains("/nonexistent"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn malformed_hist_and_bad_flags_exit_2_with_one_line() {
    let bad = tmp("bad.csv");
    std::fs::write(&bad, "lo_s,hi_s,weight\n0.2,0.21,1\n0.25,0.24,1\n").unwrap();
    let spec = format!("hist:{}", bad.display());
    // Each case with the message of the check it is about, so a flag clap rejected for
    // another reason would not pass.
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "--listen",
                "127.0.0.1:0",
                "--upstream",
                "127.0.0.1:9",
                "--rtt",
                &spec,
            ],
            "histogram line 3",
        ),
        (
            vec![
                "--listen",
                "127.0.0.1:0",
                "--upstream",
                "127.0.0.1:9",
                "--split",
                "sideways",
            ],
            "invalid split policy 'sideways': expected uplink, downlink or fraction:F",
        ),
        (
            vec!["--listen", "127.0.0.1:0"],
            "the following required arguments were not provided: --upstream",
        ),
        (
            vec![
                "--listen",
                "127.0.0.1:0",
                "--upstream",
                "127.0.0.1:9",
                "--seed",
                "x",
            ],
            "invalid value 'x' for '--seed <SEED>'",
        ),
        (
            vec![
                "--listen",
                "127.0.0.1:0",
                "--upstream",
                "127.0.0.1:9",
                "--loss",
                "-1",
            ],
            "scenario: --loss/--loss-up (network.up.loss): -1 must be a probability in [0, 1]",
        ),
    ];
    for (args, mention) in cases {
        let out = Command::new(BIN).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err:?}");
        assert!(err.contains(mention), "{args:?}: '{err}' lacks '{mention}'");
    }
    let _ = std::fs::remove_file(&bad);
}

#[test]
fn export_netem_table_writes_a_4096_entry_table() {
    let out_path = tmp("ispace.dist");
    let out = Command::new(BIN)
        .args([
            "export-netem-table",
            "--out",
            out_path.to_str().unwrap(),
            "--dev",
            "lo",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let name = out_path.file_stem().unwrap().to_string_lossy().into_owned();
    assert!(
        stdout.contains(&format!(
            "tc qdisc add dev lo root netem delay 236900us 12700us distribution {name}"
        )),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&out_path).unwrap();
    let values = common::rtt::netem::parse_dist_text(&text).unwrap();
    assert_eq!(values.len(), 4096);
    let _ = std::fs::remove_file(&out_path);
}

/// Releases onto an idle path are each warmed once (`--warm-up-us`, on by default), replies
/// due at once are not; `--warm-up-us 0` sends none. Datagrams 30 ms apart through a 10 ms
/// uplink delay: every uplink release follows more than 1 ms without a send. (A host stall
/// that wakes the thread inside its spin window skips one: at least half must be warmed.)
#[test]
fn releases_onto_an_idle_path_are_warmed_once_each() {
    const N: usize = 6;
    for (args, expected) in [(&[][..], N as u64), (&["--warm-up-us", "0"][..], 0)] {
        let (echo, stop_echo, echo_h) = echo_server();
        let report = tmp(&format!("warm{expected}.json"));
        let echo_s = echo.to_string();
        let mut all = vec![
            "--listen",
            "127.0.0.1:0",
            "--upstream",
            &echo_s,
            "--rtt",
            "const:0.01",
            "--report-json",
            report.to_str().unwrap(),
        ];
        all.extend_from_slice(args);
        let (mut child, proxy, _out) = spawn_proxy(&all);
        let client = UdpSocket::bind("127.0.0.1:0").unwrap();
        client
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut buf = [0u8; 64];
        for i in 0..N {
            thread::sleep(Duration::from_millis(30));
            client.send_to(&[i as u8; 16], proxy).unwrap();
            client.recv(&mut buf).expect("the echo comes back");
        }
        sigterm(&child.0);
        assert!(wait_with_timeout(&mut child.0, Duration::from_secs(10)).success());
        stop_echo.store(true, Ordering::Relaxed);
        echo_h.join().unwrap();
        let rep: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        let _ = std::fs::remove_file(&report);
        assert_eq!(rep["up"]["forwarded"], N as u64);
        let warmed = rep["warm_ups"].as_u64().unwrap();
        assert!(
            warmed <= expected && 2 * warmed >= expected,
            "{warmed} warm-ups for {N} releases onto an idle path, args {args:?}"
        );
    }
}
