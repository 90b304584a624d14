//! Bounded resources with real processes: the controller's session table is
//! capped and idle sessions are evicted; the proxy's release queue and rate-limit queue are
//! bounded, every excess datagram counted; memory stays flat under traffic.
//!
//! Memory is judged by flatness, not by total growth: the least-squares slope of VmRSS
//! over the second half of a run, sampled every 250 ms. In CI, `memory_stays_flat_under_traffic`
//! (30 s, bounded loopback traffic at about 15,000 datagrams a second to each process)
//! fails a leak of one `f64` per datagram, the size of the leaks the first soak found. The
//! 10-minute soak with plants is a benchmark, `#[ignore]`d: run it with `cargo test
//! --release --test reliability_bounds -- --ignored --nocapture` (`SOAK_SECS` changes its
//! length).

use ispace_integration::fixtures::{encoded, sensor_at_rest};
use ispace_integration::{controller, proxy, read_json, run_plant, scratch};
use proto::wire::Packet;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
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
    let t_sent = Instant::now();
    let first = answered(addr, 10);
    assert_eq!(first.iter().filter(|&&a| a).count(), 3, "{first:?}");
    // The eviction is awaited, not slept for: a fresh plant (waiting 100 ms) until one is
    // answered, which happens only once the three idle sessions are evicted (3 s idle; the
    // 15 s limit turns a hang into a failure).
    let mut refused = 0u64;
    let mut buf = [0u8; 512];
    loop {
        let fresh = UdpSocket::bind("127.0.0.1:0").unwrap();
        fresh
            .set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        fresh.send_to(&sensor(1, 1), addr).unwrap();
        if fresh.recv_from(&mut buf).is_ok() {
            break;
        }
        refused += 1;
        assert!(
            t_sent.elapsed() < Duration::from_secs(15),
            "no eviction in 15 s"
        );
    }
    // The sessions' last datagrams left after `t_sent`: no place may open before 3 s.
    let waited = t_sent.elapsed().as_secs_f64();
    assert!(
        waited >= 3.0,
        "a place opened {waited} s after the sessions' last datagrams, before the 3 s idle time"
    );
    // The other two places go to two of four new plants.
    let second = answered(addr, 4);
    assert_eq!(second.iter().filter(|&&a| a).count(), 2, "{second:?}");
    c.terminate();
    println!("sessions: a place opened {waited:.2} s after the sessions' last datagrams ({refused} plants refused meanwhile)");
    let r = read_json(&report);
    let k = &r["counters"];
    assert_eq!(k["sessions_opened"], 6, "{r}");
    assert!(k["sessions_evicted"].as_u64().unwrap() >= 3, "{r}");
    assert_eq!(k["drops"]["session_table_full"], 7 + refused + 2, "{r}");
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
    // One flow holds at most its share, 9 of the 10 places (an eighth, rounded down, is
    // kept for flows holding nothing); the rest is dropped as `flow_share`.
    assert_eq!(up["dropped"]["flow_share"], 91, "{r}");
    // Rate limit: 1000 B/s, 5 waiting; 100-byte datagrams every ~0.2 ms.
    let r = blast_proxy(
        &["--rtt", "none", "--rate", "1000", "--rate-queue", "5"],
        100,
        100,
    );
    let up = &r["up"];
    let full = up["dropped"]["rate_queue_full"].as_u64().unwrap();
    assert!((85..=95).contains(&full), "{r}");
    println!("proxy queues: release flow_share 91 of 100; rate_queue_full {full} of 100");
}

fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_else(|e| panic!("reading /proc/{pid}/status (did the process exit?): {e}"));
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or_else(|| panic!("no VmRSS in /proc/{pid}/status"))
}

/// Least-squares slope of `y` over `t`.
fn slope(t: &[f64], y: &[f64]) -> f64 {
    let n = t.len() as f64;
    let (mt, my) = (t.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = t.iter().zip(y).map(|(a, b)| (a - mt) * (b - my)).sum();
    let sxx: f64 = t.iter().map(|a| (a - mt) * (a - mt)).sum();
    sxy / sxx
}

/// VmRSS (kB) of the controller and the proxy, sampled every 250 ms on a thread until
/// stopped: `(t_s, controller, proxy)`.
struct RssSampler {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Vec<(f64, f64, f64)>>,
}

impl RssSampler {
    fn start(controller: u32, proxy: u32) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let t0 = Instant::now();
            let mut v = Vec::new();
            while !flag.load(Ordering::Relaxed) {
                let t = t0.elapsed().as_secs_f64();
                v.push((t, rss_kb(controller) as f64, rss_kb(proxy) as f64));
                std::thread::sleep(Duration::from_millis(250));
            }
            v
        });
        Self { stop, thread }
    }

    /// Stop; the samples and the least-squares slopes (kB/s) of the controller's and the
    /// proxy's RSS over the second half of the run.
    fn finish(self) -> (Vec<(f64, f64, f64)>, f64, f64) {
        self.stop.store(true, Ordering::Relaxed);
        let v = self.thread.join().unwrap();
        assert!(v.len() >= 8, "{} RSS samples", v.len());
        let half = &v[v.len() / 2..];
        let t: Vec<f64> = half.iter().map(|s| s.0).collect();
        let c: Vec<f64> = half.iter().map(|s| s.1).collect();
        let p: Vec<f64> = half.iter().map(|s| s.2).collect();
        let (sc, sp) = (slope(&t, &c), slope(&t, &p));
        (v, sc, sp)
    }
}

/// For `secs`, every millisecond: `per_ms` truncated sensor packets (mostly garbage) to the
/// controller at `ca` and `per_ms` well-formed ones (a new epoch each, so each is answered)
/// through the proxy at `pa`. Loopback only; the number sent to each.
fn traffic(ca: SocketAddr, pa: SocketAddr, secs: f64, per_ms: u64) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        let t0 = Instant::now();
        let mut i = 0u64;
        while t0.elapsed().as_secs_f64() < secs {
            for _ in 0..per_ms {
                let _ = s.send_to(&sensor(i, i + 1)[..(i % 130) as usize], ca);
                let _ = s.send_to(&sensor(i, i + 1), pa);
                i += 1;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        i
    })
}

/// The leaks the first soak found kept one `f64` per datagram in each report statistic
/// (the controller two, the proxy up to five): at this test's ~15,000 datagrams a second to
/// each, hundreds of kB/s. Flat means: the least-squares slope of VmRSS over the second
/// half of the run below 16 kB/s for each process. The reservoirs (100,000 values each)
/// fill within the first 10 s at this rate, so the second half sees steady state; a
/// per-datagram leak of 8 bytes in one statistic alone would be 8 B x 15,000/s = 120 kB/s.
/// Measured here: 0.00 kB/s for both in 2 runs (RSS constant over the second half); with
/// the reservoirs made unbounded (as the leaky build kept every value), 471 kB/s
/// (controller) and 577 kB/s (proxy).
const FLAT_KB_PER_S: f64 = 16.0;

/// Memory stays flat under bounded loopback traffic: one controller and one proxy (1 ms
/// delay, 2 % loss, 2 % duplication), 20 datagrams a millisecond at each for 30 s.
#[test]
fn memory_stays_flat_under_traffic() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_flat");
    let (crep, prep) = (dir.join("c.json"), dir.join("p.json"));
    // One source far past a plant's rates (a new epoch per datagram): the per-source rate
    // limits, which would drop most of it, raised, so every datagram takes the full path.
    let (mut c, ca) = controller(
        "127.0.0.1:0",
        &[
            "--report-json",
            &crep.display().to_string(),
            "--source-rate",
            "1000000",
        ],
    );
    let (mut p, pa) = proxy(
        "127.0.0.1:0",
        &ca.to_string(),
        &[
            "--max-rate-per-source",
            "1000000",
            "--rtt",
            "const:0.001",
            "--loss",
            "0.02",
            "--duplicate",
            "0.02",
            "--report-json",
            &prep.display().to_string(),
        ],
    );
    let sampler = RssSampler::start(c.0.id(), p.0.id());
    let sent = traffic(ca, pa, 30.0, 20).join().unwrap();
    let (v, sc, sp) = sampler.finish();
    assert!(p.terminate().success());
    assert!(c.terminate().success());
    let (first, last) = (v[0], v[v.len() - 1]);
    let (pr, cr) = (read_json(&prep), read_json(&crep));
    let through =
        pr["up"]["forwarded"].as_u64().unwrap() + pr["down"]["forwarded"].as_u64().unwrap();
    let handled = cr["counters"]["received"].as_u64().unwrap();
    println!(
        "flat: {sent} datagrams sent to each in {:.0} s; proxy forwarded {through}, controller received {handled}; \
         RSS controller {} -> {} kB (second-half slope {sc:.2} kB/s), proxy {} -> {} kB ({sp:.2} kB/s); bound {FLAT_KB_PER_S} kB/s",
        last.0, first.1, last.1, first.2, last.2
    );
    // The traffic was enough for a leak of one f64 per datagram to show: the reservoirs
    // filled early and the second half still moved ~100,000 datagrams each way.
    assert!(
        through > 400_000 && handled > 400_000,
        "too little traffic: {pr} {cr}"
    );
    assert!(
        sc < FLAT_KB_PER_S && sp < FLAT_KB_PER_S,
        "RSS grew over the second half: controller {sc:.2} kB/s, proxy {sp:.2} kB/s (bound {FLAT_KB_PER_S})"
    );
}

/// Memory soak: one controller and one proxy (iSpace delay, 2 % loss, duplication) stay up
/// while plants run the builtin path one after another, with a stream of garbage at both
/// (1 a millisecond each); VmRSS of both is sampled every 250 ms and printed per plant
/// run. Flat means a second-half slope below 2 kB/s each (the leaks it found grew 10 kB/s
/// in the controller and 25 kB/s in the proxy over 10 minutes), and every run reached the
/// goal. At this rate the reservoirs fill in the first 80-165 s, so a `SOAK_SECS` below
/// about 350 s judges them still filling.
#[test]
#[ignore = "10-minute soak: a benchmark, run by hand"]
fn soak_memory_stays_flat() {
    let _rt = ispace_integration::realtime();
    let secs: u64 = std::env::var("SOAK_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(600);
    // The garbage's new epochs share the plants' source (the proxy's address): the
    // controller's per-source rate raised, so the plants' first samples never wait on it.
    let (mut c, ca) = controller("127.0.0.1:0", &["--source-rate", "1000000"]);
    let (mut p, pa) = proxy(
        "127.0.0.1:0",
        &ca.to_string(),
        &["--loss", "0.02", "--duplicate", "0.02"],
    );
    let garbage = traffic(ca, pa, secs as f64, 1);
    let sampler = RssSampler::start(c.0.id(), p.0.id());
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
    let sent = garbage.join().unwrap();
    let (v, sc, sp) = sampler.finish();
    let (start, end) = (v[0], v[v.len() - 1]);
    println!(
        "SOAK {secs} s: {runs} plant runs ({goals} reached the goal), {sent} garbage datagrams to each; RSS controller {} -> {} kB (second-half slope {sc:.3} kB/s), proxy {} -> {} kB ({sp:.3} kB/s)",
        start.1, end.1, start.2, end.2
    );
    c.terminate();
    p.terminate();
    assert_eq!(goals, runs);
    assert!(
        sc < 2.0 && sp < 2.0,
        "RSS grew over the second half: controller {sc:.3} kB/s, proxy {sp:.3} kB/s"
    );
}
