//! Under attack, on loopback: each attack runs while a legitimate plant runs `turn90`
//! (small sizes for CI), and the plant's J and commands are compared with the same run
//! without the attack (docs/RELIABILITY.md, "Under attack").
//!
//! * keyed: the plant's latest sealed sample, captured by a relay, replayed from 256
//!   loopback addresses (127.0.1.x), 20 copies per sample;
//! * unkeyed, `--middleware stream`: 150 samples/s reporting an RTT of 3,600 s, against the
//!   default controller and against one whose handling budget the attack exceeds;
//! * unkeyed: 10,000 plant ids from one address (another IP than the plant's), then 20
//!   new ids per millisecond;
//! * through netem-proxy (`--rtt const:0.2`): 1,024 sources of one 7-byte datagram each
//!   (the flow table's size) before the plant starts; one source (another IP than the
//!   plant's) sending up to 33,000 datagrams a second during the run.

use ispace_integration::{controller, read_json, run_plant, scratch};
use proto::wire;
use serde_json::Value;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const KEY: &str = "security test key: 0123456789abcdef0123456789abcdef\n";

/// Run the plant against `to` on turn90, in the periodic loop, the default (judged on J:
/// through the proxy's 0.2 s, the stop-and-wait loop's J jumps by up to a quarter between
/// runs on a loaded host, docs/RELIABILITY.md "Why the periodic loop"); its summary.
fn plant_run(dir: &std::path::Path, name: &str, to: SocketAddr, extra: &[&str]) -> Value {
    let summary = dir.join(format!("{name}.json"));
    let s = summary.display().to_string();
    let args = [
        &[
            "--loop",
            "periodic",
            "--path",
            "turn90",
            "--max-time",
            "40",
            "--summary-json",
            &s,
        ][..],
        extra,
    ]
    .concat();
    let out = run_plant(&to.to_string(), "127.0.0.1:0", &args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    read_json(&summary)
}

/// Whether the run reached the goal, its J (the summary's `j`, with the plant's weights),
/// its commands applied and its J1 (the path-following term, printed beside J).
fn figures(v: &Value) -> (bool, f64, u64, f64) {
    (
        v["reached_goal"].as_bool().unwrap_or(false),
        v["j"].as_f64().unwrap_or(f64::NAN),
        v["commands_applied"].as_u64().unwrap_or(0),
        v["j1"].as_f64().unwrap_or(f64::NAN),
    )
}

/// The legitimate plant reached the goal under attack, with J within 10 % of the run
/// without it.
fn check(what: &str, base: &Value, attacked: &Value, sent: u64) -> Result<(), String> {
    let (g0, j0, c0, j10) = figures(base);
    let (g1, j1, c1, j11) = figures(attacked);
    println!(
        "{what}: without: goal {g0}, J {j0:.4} (J1 {j10:.4}), {c0} commands; with ({sent} attack datagrams): goal {g1}, J {j1:.4} (J1 {j11:.4}), {c1} commands"
    );
    if !(g0 && g1) {
        return Err(format!("{what}: the plant did not reach the goal"));
    }
    if (j1 - j0).abs() > 0.10 * j0 {
        return Err(format!("{what}: J {j1} against {j0} without the attack"));
    }
    Ok(())
}

fn judge(what: &str, base: &Value, attacked: &Value, sent: u64) {
    if let Err(e) = check(what, base, attacked, sent) {
        panic!("{e}");
    }
}

/// Run `attack` on a thread until the plant's run ends; the datagrams it sent.
fn during(
    attack: impl FnOnce(&AtomicBool) -> u64 + Send + 'static,
    run: impl FnOnce() -> Value,
) -> (Value, u64) {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let t = std::thread::spawn(move || attack(&flag));
    let v = run();
    stop.store(true, Ordering::Relaxed);
    (v, t.join().unwrap())
}

/// A relay plant <-> controller that keeps the latest sealed sensor datagram.
fn relay(ctrl: SocketAddr, stop: Arc<AtomicBool>, captured: Arc<Mutex<Vec<u8>>>) -> SocketAddr {
    let front = UdpSocket::bind("127.0.0.1:0").unwrap();
    let back = UdpSocket::bind("127.0.0.1:0").unwrap();
    back.connect(ctrl).unwrap();
    for s in [&front, &back] {
        s.set_read_timeout(Some(Duration::from_millis(2))).unwrap();
    }
    let addr = front.local_addr().unwrap();
    std::thread::spawn(move || {
        let mut plant = None;
        let mut buf = [0u8; 2048];
        while !stop.load(Ordering::Relaxed) {
            if let Ok((n, from)) = front.recv_from(&mut buf) {
                plant = Some(from);
                if buf[4] == proto::auth::AUTH_VERSION && buf[5] == wire::KIND_SENSOR {
                    *captured.lock().unwrap() = buf[..n].to_vec();
                }
                let _ = back.send(&buf[..n]);
            }
            if let (Ok(n), Some(p)) = (back.recv(&mut buf), plant) {
                let _ = front.send_to(&buf[..n], p);
            }
        }
    });
    addr
}

#[test]
fn a_captured_packet_replayed_from_many_addresses() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("security_replay");
    let key = dir.join("k.key");
    std::fs::write(&key, KEY).unwrap();
    let k = key.display().to_string();
    let keyed = ["--key-file", k.as_str()];
    let (mut c, addr) = controller("127.0.0.1:0", &[&["--path", "turn90"][..], &keyed].concat());
    let base = plant_run(&dir, "base", addr, &keyed);
    let stop = Arc::new(AtomicBool::new(false));
    let captured = Arc::new(Mutex::new(Vec::new()));
    let front = relay(addr, stop.clone(), captured.clone());
    let cap = captured.clone();
    let (attacked, sent) = during(
        move |flag| {
            let socks: Vec<UdpSocket> = (1..=255u8)
                .filter_map(|x| UdpSocket::bind(format!("127.0.1.{x}:0")).ok())
                .collect();
            let mut sent = 0;
            while !flag.load(Ordering::Relaxed) {
                let p = cap.lock().unwrap().clone();
                if !p.is_empty() {
                    for s in &socks {
                        sent += u64::from(s.send_to(&p, addr).is_ok());
                    }
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            sent
        },
        || plant_run(&dir, "attacked", front, &keyed),
    );
    stop.store(true, Ordering::Relaxed);
    c.terminate();
    judge("replay from 255 addresses (keyed)", &base, &attacked, sent);
    assert!(sent > 1000, "{sent} replays sent");
}

/// `per_ms` samples a millisecond (or one every 6.667 ms: 150 a second, with 0) reporting an
/// RTT of 3,600 s, from a second address as plant id 1, against `--middleware stream`;
/// the controller's report.
fn an_hour_of_rtt(tag: &str, per_ms: u64) -> Value {
    let dir = scratch(tag);
    let stream = ["--middleware", "stream"];
    let report = dir.join("controller.json");
    let r = report.display().to_string();
    let (mut c, addr) = controller(
        "127.0.0.1:0",
        &[&["--path", "turn90", "--report-json", &r][..], &stream].concat(),
    );
    let base = plant_run(&dir, "base", addr, &stream);
    let (attacked, sent) = during(
        move |flag| {
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut k = 1;
            while !flag.load(Ordering::Relaxed) {
                for _ in 0..per_ms.max(1) {
                    let _ = s.send_to(&wire::samples::at_rest(1, k, 3600.0), addr);
                    k += 1;
                }
                let pause = if per_ms == 0 { 6_667 } else { 1_000 };
                std::thread::sleep(Duration::from_micros(pause));
            }
            k - 1
        },
        || plant_run(&dir, "attacked", addr, &stream),
    );
    c.terminate();
    judge(
        &match per_ms {
            0 => "150 samples/s of RTT 3,600 s (stream)".to_string(),
            n => format!("{n},000 samples/s of RTT 3,600 s (stream)"),
        },
        &base,
        &attacked,
        sent,
    );
    read_json(&report)
}

#[test]
fn samples_reporting_an_rtt_of_an_hour() {
    let _rt = ispace_integration::realtime();
    an_hour_of_rtt("security_rtt", 0);
    // 2,000 a second: their decisions (0.3-1.3 ms each) cost more than the default budget
    // of 0.25 s a second, and are answered less; the plant's (about 0.2 ms each, 100 a
    // second) are not.
    let r = an_hour_of_rtt("security_rtt_budget", 2);
    let c = &r["counters"];
    let over = c["drops"]["cpu_budget"].as_u64().unwrap_or(0);
    println!(
        "2,000 samples/s: {over} over budget (cpu_budget), {} replies of {} received",
        c["replies"], c["received"]
    );
    assert!(over > 0, "the attack never exceeded its budget: {r}");
}

#[test]
fn ten_thousand_plant_ids_from_one_address() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("security_ids");
    let report = dir.join("controller.json");
    let r = report.display().to_string();
    let (mut c, addr) = controller("127.0.0.1:0", &["--path", "turn90", "--report-json", &r]);
    let base = plant_run(&dir, "base", addr, &[]);
    // From another IP than the plant's (127.0.0.1): the per-source limits tell them apart.
    let s = UdpSocket::bind("127.0.3.1:0").unwrap();
    for id in 1_000..11_000 {
        let _ = s.send_to(&wire::samples::at_rest(id, 1, 0.0), addr);
    }
    let (attacked, sent) = during(
        move |flag| {
            let mut id = 11_000;
            while !flag.load(Ordering::Relaxed) {
                for _ in 0..20 {
                    let _ = s.send_to(&wire::samples::at_rest(id, 1, 0.0), addr);
                    id += 1;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            u64::from(id - 1_000)
        },
        || plant_run(&dir, "attacked", addr, &["--id", "7"]),
    );
    c.terminate();
    judge("10,000+ plant ids from one address", &base, &attacked, sent);
    let r = read_json(&report);
    let d = &r["counters"]["drops"];
    println!(
        "plant ids: {} dropped source_rate, {} source_session_cap, {} session_table_full",
        d["source_rate"], d["source_session_cap"], d["session_table_full"]
    );
    assert!(d["source_rate"].as_u64().unwrap_or(0) > 0, "{r}");
}

/// Through a 0.2 s RTT one run's J1 differs from the next by up to a third on this shared VM,
/// attack or not (0.079 to 0.105 in three runs without one): `n` pairs (each printed), every
/// run reaching the goal, and the median J of the attacked runs within 10 % of the median
/// of the runs without.
fn median_of_pairs(what: &str, n: usize, mut pair: impl FnMut() -> (Value, Value, u64)) {
    let (mut base, mut attacked, mut sent) = (Vec::new(), Vec::new(), 0);
    for _ in 0..n {
        let (b, a, k) = pair();
        let _ = check(what, &b, &a, k);
        base.push(b);
        attacked.push(a);
        sent += k;
    }
    for v in base.iter().chain(&attacked) {
        assert!(figures(v).0, "{what}: a run did not reach the goal: {v}");
    }
    let median = |v: &mut Vec<Value>| {
        v.sort_by(|x, y| figures(x).1.total_cmp(&figures(y).1));
        v[v.len() / 2].clone()
    };
    judge(
        &format!("{what}, medians of {n}"),
        &median(&mut base),
        &median(&mut attacked),
        sent,
    );
}

/// The plant through a proxy (`--rtt const:0.2`) in front of the controller.
fn through_proxy(
    tag: &str,
    report: Option<&str>,
) -> (
    std::path::PathBuf,
    ispace_integration::Proc,
    ispace_integration::Proc,
    SocketAddr,
) {
    let dir = scratch(tag);
    let (c, ctrl) = controller("127.0.0.1:0", &["--path", "turn90"]);
    let mut args = vec!["--rtt", "const:0.2"];
    if let Some(r) = report {
        args.extend(["--report-json", r]);
    }
    let (p, front) = ispace_integration::proxy("127.0.0.1:0", &ctrl.to_string(), &args);
    (dir, c, p, front)
}

#[test]
fn a_thousand_one_datagram_sources_at_the_proxy() {
    let _rt = ispace_integration::realtime();
    median_of_pairs("1,024 one-datagram proxy flows", 3, || {
        let (dir, mut c, mut p, front) = through_proxy("security_flows", None);
        let base = plant_run(&dir, "base", front, &[]);
        // 1,024 sources of one 7-byte datagram each, never answered: the flow table's size.
        let socks: Vec<UdpSocket> = (0..1024)
            .map(|_| UdpSocket::bind("127.0.0.1:0").unwrap())
            .collect();
        for s in &socks {
            let _ = s.send_to(b"7 bytes", front);
        }
        std::thread::sleep(Duration::from_millis(300));
        let attacked = plant_run(&dir, "attacked", front, &[]);
        p.terminate();
        c.terminate();
        (base, attacked, 1024)
    });
}

#[test]
fn one_source_flooding_the_proxy() {
    let _rt = ispace_integration::realtime();
    median_of_pairs("one source flooding the proxy", 3, || {
        let report = scratch("security_proxy_flood_report").join("proxy.json");
        let r = report.display().to_string();
        let (dir, mut c, mut p, front) = through_proxy("security_proxy_flood", Some(&r));
        let base = plant_run(&dir, "base", front, &[]);
        let (attacked, sent) = during(
            move |flag| {
                // From another IP than the plant's: past its 10,000 a second, `source_rate`.
                let s = UdpSocket::bind("127.0.2.1:0").unwrap();
                let mut sent = 0;
                // Up to 33,000 a second: with a 0.2 s delay, more than the 4,096-place release
                // queue holds, so without a per-flow share the plant's datagrams would find it
                // full.
                while !flag.load(Ordering::Relaxed) {
                    for _ in 0..33 {
                        sent += u64::from(s.send_to(b"flood!!", front).is_ok());
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                sent
            },
            || plant_run(&dir, "attacked", front, &[]),
        );
        p.terminate();
        c.terminate();
        let up = &read_json(&report)["up"]["dropped"];
        println!(
            "proxy flood: {} source_rate, {} flow_share",
            up["source_rate"], up["flow_share"]
        );
        (base, attacked, sent)
    });
}
