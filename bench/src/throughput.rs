//! Benchmark 6: proxy throughput. A sender thread offers 64-byte datagrams at a paced
//! rate (`--rate`, default 300,000/s; 0 = as fast as it can) in `sendmmsg` bursts of 64
//! for a few seconds to the real `netem-proxy` (iSpace histogram delays, so about
//! 0.24 s x rate datagrams wait in its release queue); a sink thread counts what comes out
//! (`recvmmsg`). Forwarded per second = datagrams the sink received / sending time;
//! memory = the proxy's peak RSS (VmHWM). Baseline: a plain recv/send forwarder thread
//! with no delay, same sender and sink.

use crate::release::set_rcvbuf;
use crate::util::{self, Row};
use shell::mmsg::{RecvBatch, SendBatch};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

struct Sink {
    addr: SocketAddr,
    count: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

fn sink() -> anyhow::Result<Sink> {
    let s = UdpSocket::bind("127.0.0.1:0")?;
    set_rcvbuf(&s, 32 << 20);
    s.set_read_timeout(Some(Duration::from_millis(50)))?;
    let addr = s.local_addr()?;
    let count = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let (c, st) = (count.clone(), stop.clone());
    std::thread::spawn(move || {
        let mut rb = RecvBatch::new(64);
        let mut buf = [0u8; 2048];
        while !st.load(Ordering::Relaxed) {
            match rb.recv(s.as_raw_fd()) {
                Ok(n) => {
                    c.fetch_add(n as u64, Ordering::Relaxed);
                }
                // Nothing queued: block (with the 50 ms timeout) for the next one.
                Err(_) => {
                    if s.recv(&mut buf).is_ok() {
                        c.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    });
    Ok(Sink { addr, count, stop })
}

/// Offer datagrams to `to` for `secs` at `rate`/s (0: unpaced), in bursts of 64 per
/// `sendmmsg`; returns how many were sent.
fn blast(to: SocketAddr, secs: f64, rate: f64) -> anyhow::Result<u64> {
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(to)?;
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(secs);
    let payload = [7u8; 64];
    let mut sb = SendBatch::new(64);
    let mut n = 0u64;
    loop {
        let now = Instant::now();
        if now >= end {
            break;
        }
        if rate > 0.0 && n as f64 >= rate * (now - start).as_secs_f64() {
            std::thread::sleep(Duration::from_micros(100));
            continue;
        }
        for _ in 0..64 {
            sb.push_connected(&payload);
        }
        sb.send_all(s.as_raw_fd(), |_, r| {
            if r.is_ok() {
                n += 1;
            }
        });
    }
    Ok(n)
}

/// Wait until the sink count stops growing for `quiet`.
fn settle(count: &AtomicU64, quiet: Duration) -> u64 {
    let mut last = count.load(Ordering::Relaxed);
    loop {
        std::thread::sleep(quiet);
        let now = count.load(Ordering::Relaxed);
        if now == last {
            return now;
        }
        last = now;
    }
}

struct ProxyRun {
    rate: f64,
    offered: f64,
    read: u64,
    drops: String,
    hwm_kib: u64,
}

fn proxy_run(
    secs: f64,
    rate: f64,
    extra: &[&str],
    dir: &std::path::Path,
) -> anyhow::Result<ProxyRun> {
    let sk = sink()?;
    let report = dir.join(format!("proxy{}.json", extra.len()));
    let mut c = Command::new(util::proxy_bin());
    c.args([
        "--listen",
        "127.0.0.1:0",
        "--upstream",
        &sk.addr.to_string(),
    ])
    .args([
        "--rtt",
        "builtin:ispace",
        "--seed",
        "3",
        "--queue",
        "1000000",
        // The blast is one source far beyond a plant's rate.
        "--max-rate-per-source",
        "1000000000",
    ])
    .args(extra)
    .arg("--report-json")
    .arg(&report);
    let mut proxy = util::spawn_server(c)?;
    let sent = blast(proxy.addr, secs, rate)?;
    let got = settle(&sk.count, Duration::from_millis(600));
    let hwm_kib = util::vm_hwm_kib(proxy.child.id()).unwrap_or(0);
    util::terminate(&mut proxy.child)?;
    sk.stop.store(true, Ordering::Relaxed);
    let rep = util::read_json(&report)?;
    Ok(ProxyRun {
        rate: got as f64 / secs,
        offered: sent as f64 / secs,
        read: rep["up"]["received"].as_u64().unwrap_or(0),
        drops: rep["up"]["dropped"].to_string(),
        hwm_kib,
    })
}

pub fn run(secs: f64, rate: f64) -> anyhow::Result<Vec<Row>> {
    let dir = util::scratch("throughput")?;
    let rt = proxy_run(secs, rate, &[], &dir)?;
    let nrt = proxy_run(secs, rate, &["--no-realtime"], &dir)?;
    // Baseline: plain forwarder, no delay.
    let sk2 = sink()?;
    let fwd = UdpSocket::bind("127.0.0.1:0")?;
    set_rcvbuf(&fwd, 32 << 20);
    fwd.set_read_timeout(Some(Duration::from_millis(50)))?;
    let faddr = fwd.local_addr()?;
    let to = sk2.addr;
    let stop = Arc::new(AtomicBool::new(false));
    let st = stop.clone();
    let t = std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        while !st.load(Ordering::Relaxed) {
            if let Ok(n) = fwd.recv(&mut buf) {
                let _ = fwd.send_to(&buf[..n], to);
            }
        }
    });
    let bsent = blast(faddr, secs, rate)?;
    let bgot = settle(&sk2.count, Duration::from_millis(300));
    stop.store(true, Ordering::Relaxed);
    sk2.stop.store(true, Ordering::Relaxed);
    let _ = t.join();
    let brate = bgot as f64 / secs;
    let best = rt.rate.max(nrt.rate);
    let line = |r: &ProxyRun| {
        format!(
            "{:.0} /s (offered {:.0} /s, proxy read {}, drops {})",
            r.rate, r.offered, r.read, r.drops
        )
    };
    Ok(vec![
        Row::new(
            "6. proxy throughput with delay scheduling (default: SCHED_FIFO datapath thread)",
            ">= 200000 /s",
            line(&rt),
            format!(
                "plain forwarder, no delay: {brate:.0} /s (offered {:.0} /s)",
                bsent as f64 / secs
            ),
        )
        .ratio(rt.rate / brate)
        .pass(rt.rate >= 200_000.0),
        Row::new(
            "6. proxy throughput, --no-realtime",
            ">= 200000 /s",
            line(&nrt),
            format!("plain forwarder: {brate:.0} /s"),
        )
        .ratio(nrt.rate / brate)
        .pass(nrt.rate >= 200_000.0),
        Row::new(
            "6. proxy peak RSS during the throughput runs",
            "bounded",
            format!(
                "{:.1} / {:.1} MiB (queue bound 1e6 datagrams), best rate {best:.0} /s",
                rt.hwm_kib as f64 / 1024.0,
                nrt.hwm_kib as f64 / 1024.0
            ),
            String::new(),
        )
        .pass(rt.hwm_kib > 0 && rt.hwm_kib < 1 << 20),
    ])
}
