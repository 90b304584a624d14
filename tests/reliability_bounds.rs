//! Bounded resources with real processes: the controller's session table is
//! capped and idle sessions are evicted; the proxy's release queue and rate-limit queue are
//! bounded, every excess datagram counted. The 10-minute memory soak is `#[ignore]`d (run
//! it with `cargo test --release --test reliability_bounds -- --ignored --nocapture`;
//! `SOAK_SECS` changes its length).

use common::fixtures::{encoded, sensor_at_rest};
use common::wire::Packet;
use ispace_integration::{controller, proxy, read_json, run_plant, scratch};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

fn sensor(epoch: u64, seq: u64) -> Vec<u8> {
    encoded(&Packet::Sensor(sensor_at_rest(1, epoch, seq)))
}

/// Send one sample from each of `n` fresh sockets at once; which were answered.
fn answered(to: SocketAddr, n: usize) -> Vec<bool> {
    let socks: Vec<UdpSocket> = (0..n)
        .map(|_| UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    for s in &socks {
        s.send_to(&sensor(1, 1), to).unwrap();
    }
    let mut buf = [0u8; 512];
    socks
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let wait = if i == 0 { 2000 } else { 100 };
            s.set_read_timeout(Some(Duration::from_millis(wait)))
                .unwrap();
            s.recv_from(&mut buf).is_ok()
        })
        .collect()
}

#[test]
fn controller_session_table_is_capped_and_idle_sessions_are_evicted() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_sessions");
    let report = dir.join("c.json");
    let (mut c, addr) = controller(
        "127.0.0.1:0",
        &[
            "--max-sessions",
            "3",
            "--session-idle",
            "3",
            "--report-json",
            &report.display().to_string(),
        ],
    );
    let first = answered(addr, 10);
    assert_eq!(first.iter().filter(|&&a| a).count(), 3, "{first:?}");
    // After the idle time the three sessions are evicted and three new plants get in.
    std::thread::sleep(Duration::from_millis(3500));
    let second = answered(addr, 5);
    assert_eq!(second.iter().filter(|&&a| a).count(), 3, "{second:?}");
    c.terminate();
    let r = read_json(&report);
    let k = &r["counters"];
    assert_eq!(k["sessions_opened"], 6, "{r}");
    assert!(k["sessions_evicted"].as_u64().unwrap() >= 3, "{r}");
    assert_eq!(k["drops"]["session_table_full"], 9, "{r}");
    assert!(r["sessions_at_end"].as_u64().unwrap() <= 3);
}

fn blast_proxy(extra: &[&str], n: usize, size: usize) -> serde_json::Value {
    let dir = scratch(&format!(
        "reliability_proxy_queue_{}",
        extra.join("_").replace([':', '.'], "")
    ));
    let report = dir.join("p.json");
    let sink = UdpSocket::bind("127.0.0.1:0").unwrap();
    let sink_addr = sink.local_addr().unwrap().to_string();
    let rep = report.display().to_string();
    let (mut p, addr) = proxy(
        "127.0.0.1:0",
        &sink_addr,
        &[&["--report-json", rep.as_str()], extra].concat(),
    );
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    let payload = vec![7u8; size];
    for _ in 0..n {
        s.send_to(&payload, addr).unwrap();
        std::thread::sleep(Duration::from_micros(200));
    }
    std::thread::sleep(Duration::from_millis(200));
    p.terminate();
    read_json(&report)
}

#[test]
fn proxy_queues_are_bounded_and_excess_is_counted() {
    let _rt = ispace_integration::realtime();
    // Release queue: 10 places, 1 s delay, 100 datagrams in 20 ms.
    let r = blast_proxy(&["--rtt", "const:1", "--queue", "10"], 100, 50);
    let up = &r["up"];
    assert_eq!(up["received"], 100, "{r}");
    assert_eq!(up["dropped"]["queue_full"], 90, "{r}");
    // Rate limit: 1000 B/s, 5 waiting; 100-byte datagrams every ~0.2 ms.
    let r = blast_proxy(
        &["--rtt", "none", "--rate", "1000", "--rate-queue", "5"],
        100,
        100,
    );
    let up = &r["up"];
    let full = up["dropped"]["rate_queue_full"].as_u64().unwrap();
    assert!((85..=95).contains(&full), "{r}");
    println!("proxy queues: release queue_full 90 of 100; rate_queue_full {full} of 100");
}

fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// Memory soak: one controller and one proxy (iSpace delay, 2 % loss, duplication) stay up
/// while plants run the builtin path one after another, with a stream of garbage at both;
/// prints VmRSS of the controller and the proxy at start and end.
#[test]
#[ignore = "10-minute soak; run by hand (see the module docs)"]
fn soak_memory_stays_flat() {
    let _rt = ispace_integration::realtime();
    let secs: u64 = std::env::var("SOAK_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(600);
    let (mut c, ca) = controller("127.0.0.1:0", &[]);
    let (mut p, pa) = proxy(
        "127.0.0.1:0",
        &ca.to_string(),
        &["--loss", "0.02", "--duplicate", "0.02"],
    );
    let garbage = std::thread::spawn(move || {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        let t0 = Instant::now();
        let mut i = 0u64;
        while t0.elapsed().as_secs() < secs {
            let _ = s.send_to(&sensor(i, i + 1)[..(i % 130) as usize], ca);
            let _ = s.send_to(&sensor(i, i + 1), pa);
            i += 1;
            std::thread::sleep(Duration::from_millis(1));
        }
        i
    });
    std::thread::sleep(Duration::from_secs(2));
    let start = (rss_kb(c.0.id()), rss_kb(p.0.id()));
    let t0 = Instant::now();
    let mut runs = 0;
    let mut goals = 0;
    while t0.elapsed().as_secs() < secs {
        let dir = scratch("reliability_soak");
        let j = dir.join("s.json").display().to_string();
        let out = run_plant(&pa.to_string(), "127.0.0.1:0", &["--summary-json", &j]);
        runs += 1;
        if out.status.success() && read_json(&dir.join("s.json"))["reached_goal"] == true {
            goals += 1;
        }
        println!(
            "soak t={:.0}s runs {runs} goals {goals} rss controller {} kB proxy {} kB",
            t0.elapsed().as_secs_f64(),
            rss_kb(c.0.id()),
            rss_kb(p.0.id())
        );
    }
    let end = (rss_kb(c.0.id()), rss_kb(p.0.id()));
    let sent = garbage.join().unwrap();
    println!(
        "SOAK {secs} s: {runs} plant runs ({goals} reached the goal), {sent} garbage datagrams to each; RSS controller {} -> {} kB, proxy {} -> {} kB",
        start.0, end.0, start.1, end.1
    );
    c.terminate();
    p.terminate();
    assert_eq!(goals, runs);
    assert!(end.0 < start.0 + 16 * 1024 && end.1 < start.1 + 16 * 1024);
}
