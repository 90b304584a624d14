//! Benchmark 1: proxy release accuracy. A paced sender (this process) sends numbered
//! datagrams through the real `netem-proxy` (iSpace histogram, uplink split) to an
//! independent receiver process (`bench __receiver`), which takes the kernel's arrival
//! timestamp of each (`SO_TIMESTAMPNS`, converted to `CLOCK_MONOTONIC`). The scheduled
//! release of datagram k is `proxy epoch + t_s + delay_s` from the proxy's `--record` trace
//! (k-th `up` line = sequence k); the proxy's epoch on the monotonic clock is bounded from
//! below by `max_k(send_k - t_s_k)` (it cannot receive before we send), so the error we
//! report over-states the true one by at most the quickest inbound hop (a few us).
//! Baseline: the same delays applied by a tokio `sleep_until` per datagram, in this process.

use crate::proxy_record;
use crate::util::{self, quantile, us, Row};
use anyhow::{bail, Context};
use common::rtt::{RttModel, RttSpec};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// `bench __receiver --count N`: print `listening on ADDR`, then receive datagrams until N
/// arrived or 3 s pass without one, then print `seq mono_arrival_ns` lines and `end`.
pub fn receiver(count: usize) -> anyhow::Result<()> {
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    plant::stamped::enable_timestamps(&sock)?;
    set_rcvbuf(&sock, 8 << 20);
    println!("listening on {}", sock.local_addr()?);
    std::io::stdout().flush()?;
    let off = util::realtime_minus_mono();
    let mut got: Vec<(u64, i128)> = Vec::with_capacity(count);
    let mut buf = [0u8; 2048];
    let mut idle = Instant::now();
    while got.len() < count && idle.elapsed() < Duration::from_secs(3) {
        let mut p = libc::pollfd {
            fd: sock.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        if unsafe { libc::poll(&mut p, 1, 100) } <= 0 {
            continue;
        }
        while let Ok((n, _, stamp)) = plant::stamped::recv_stamped(&sock, &mut buf) {
            if n >= 8 {
                let seq = u64::from_le_bytes(buf[..8].try_into()?);
                let t = stamp.map(|s| s - off).unwrap_or_else(util::mono_ns);
                got.push((seq, t));
                idle = Instant::now();
            }
        }
    }
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (s, t) in got {
        writeln!(out, "{s} {t}")?;
    }
    writeln!(out, "end")?;
    Ok(())
}

/// One receive-buffer request for the bench's sockets: `shell::mmsg::set_rcvbuf`.
pub fn set_rcvbuf(sock: &impl AsRawFd, bytes: libc::c_int) {
    shell::mmsg::set_rcvbuf(sock.as_raw_fd(), bytes);
}

fn start_receiver(count: usize) -> anyhow::Result<util::Server> {
    let mut c = Command::new(std::env::current_exe()?);
    c.args(["__receiver", "--count", &count.to_string()]);
    util::spawn_server(c)
}

fn collect(r: util::Server) -> anyhow::Result<Vec<Option<i128>>> {
    let mut arr = Vec::new();
    r.lines_until_end(|line| {
        let mut it = line.split_whitespace();
        let s: usize = it.next().context("seq")?.parse()?;
        let t: i128 = it.next().context("t")?.parse()?;
        if arr.len() <= s {
            arr.resize(s + 1, None);
        }
        arr[s] = Some(t);
        Ok(())
    })?;
    Ok(arr)
}

/// Send `n` datagrams at `rate`/s to `to`; returns each send instant (mono ns).
fn send_paced(to: SocketAddr, n: usize, rate: f64) -> anyhow::Result<Vec<i128>> {
    let s = UdpSocket::bind("127.0.0.1:0")?;
    let start = Instant::now() + Duration::from_millis(20);
    let mut sent = Vec::with_capacity(n);
    let mut payload = [0u8; 64];
    for k in 0..n {
        util::wait_until(start + Duration::from_secs_f64(k as f64 / rate));
        payload[..8].copy_from_slice(&(k as u64).to_le_bytes());
        let t = util::mono_ns();
        s.send_to(&payload, to)?;
        sent.push(t);
    }
    Ok(sent)
}

/// Errors (s) of the real proxy and of the tokio baseline, and the proxy's own report.
pub fn run(n: usize, rate: f64) -> anyhow::Result<Vec<Row>> {
    let dir = util::scratch("release")?;
    let proxy = through_proxy(&dir, n, rate)?;
    // --- the tokio baseline
    let base = tokio_baseline(n, rate)?;
    // --- the floor: one loopback hop, send call to the receiver's kernel stamp
    let hop = hop(n.min(2000), rate)?;
    let Proxied {
        err,
        lost,
        self_p50,
        self_p99,
        rt,
    } = proxy;
    let (p50, p99) = (quantile(&err, 0.5), quantile(&err, 0.99));
    let (b50, b99) = (quantile(&base, 0.5), quantile(&base, 0.99));
    Ok(vec![
        Row::new(
            "1. proxy release error p50 (independent receiver)",
            "<= 20 us",
            us(p50),
            format!(
                "tokio sleep: {}; one loopback hop alone: {}",
                us(b50),
                us(quantile(&hop, 0.5))
            ),
        )
        .ratio(b50 / p50)
        .pass(p50 <= 20e-6 && lost == 0),
        Row::new(
            "1. proxy release error p99 (independent receiver)",
            "<= 100 us",
            format!(
                "{} (max {}, {lost} lost of {n}; proxy's own p50/p99 {}/{}, SCHED_FIFO {rt})",
                us(p99),
                us(err.iter().cloned().fold(f64::NAN, f64::max)),
                us(self_p50),
                us(self_p99)
            ),
            format!(
                "tokio sleep: {}; one loopback hop alone: {}",
                us(b99),
                us(quantile(&hop, 0.99))
            ),
        )
        .ratio(b99 / p99)
        .pass(p99 <= 100e-6 && lost == 0),
    ])
}

/// The real proxy's figures: release errors (s), datagrams lost, its own release-error
/// p50/p99 (s) and whether it ran `SCHED_FIFO`.
struct Proxied {
    err: Vec<f64>,
    lost: usize,
    self_p50: f64,
    self_p99: f64,
    rt: bool,
}

/// `n` datagrams at `rate`/s through the real proxy (trace and report in `dir`) to an
/// independent receiver.
fn through_proxy(dir: &Path, n: usize, rate: f64) -> anyhow::Result<Proxied> {
    let recv = start_receiver(n)?;
    let record = dir.join("record.csv");
    let report = dir.join("proxy.json");
    let mut c = proxy_record::ispace_proxy(recv.addr, 7, &record);
    c.arg("--report-json").arg(&report);
    let mut proxy = util::spawn_server(c)?;
    let sent = send_paced(proxy.addr, n, rate)?;
    let arrivals = collect(recv)?;
    util::terminate(&mut proxy.child)?;
    let text = std::fs::read_to_string(&record)?;
    let sched = proxy_record::lines(&text, "up")?;
    if sched.len() != n {
        bail!("proxy recorded {} of {n} datagrams", sched.len());
    }
    let epoch = (0..n)
        .map(|k| sent[k] - (sched[k].t_s * 1e9).round() as i128)
        .max()
        .unwrap_or(0);
    let mut err = Vec::with_capacity(n);
    for (k, r) in sched.iter().enumerate() {
        if let Some(Some(a)) = arrivals.get(k) {
            let s = epoch + ((r.t_s + r.delay_s) * 1e9).round() as i128;
            err.push((a - s) as f64 * 1e-9);
        }
    }
    let rep = util::read_json(&report)?;
    Ok(Proxied {
        lost: n - err.len(),
        err,
        self_p50: rep["release_error_up_s"]["p50"]
            .as_f64()
            .unwrap_or(f64::NAN),
        self_p99: rep["release_error_up_s"]["p99"]
            .as_f64()
            .unwrap_or(f64::NAN),
        rt: rep["realtime"].as_bool().unwrap_or(false),
    })
}

/// One-way times (s) of `m` datagrams at `rate`/s straight to a receiver, no proxy.
fn hop(m: usize, rate: f64) -> anyhow::Result<Vec<f64>> {
    let r = start_receiver(m)?;
    let to = r.addr;
    let sent_direct = send_paced(to, m, rate)?;
    let arr = collect(r)?;
    Ok((0..m)
        .filter_map(|k| {
            arr.get(k)
                .copied()
                .flatten()
                .map(|a| (a - sent_direct[k]) as f64 * 1e-9)
        })
        .collect())
}

/// The same delays (same model and seed) applied by `tokio::time::sleep_until`.
fn tokio_baseline(n: usize, rate: f64) -> anyhow::Result<Vec<f64>> {
    let recv = start_receiver(n)?;
    let to = recv.addr;
    let listen = UdpSocket::bind("127.0.0.1:0")?;
    let addr = listen.local_addr()?;
    listen.set_nonblocking(true)?;
    let mut model = RttModel::new(&RttSpec::BuiltinIspace, None, 7, 0.0)?;
    let worker = std::thread::spawn(move || -> anyhow::Result<Vec<(u64, i128)>> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        rt.block_on(async move {
            let sock = std::sync::Arc::new(tokio::net::UdpSocket::from_std(listen)?);
            let mut sched = Vec::with_capacity(n);
            let mut buf = [0u8; 2048];
            let mut tasks = Vec::with_capacity(n);
            while sched.len() < n {
                let Ok(Ok((len, _))) =
                    tokio::time::timeout(Duration::from_secs(3), sock.recv_from(&mut buf)).await
                else {
                    break;
                };
                let (now, t) = (Instant::now(), util::mono_ns());
                let d = model.next_rtt();
                let seq = u64::from_le_bytes(buf[..8].try_into()?);
                sched.push((seq, t + (d * 1e9).round() as i128));
                let data = buf[..len].to_vec();
                let s = sock.clone();
                tasks.push(tokio::spawn(async move {
                    tokio::time::sleep_until((now + Duration::from_secs_f64(d)).into()).await;
                    let _ = s.send_to(&data, to).await;
                }));
            }
            for t in tasks {
                let _ = t.await;
            }
            Ok(sched)
        })
    });
    send_paced(addr, n, rate)?;
    let arrivals = collect(recv)?;
    let sched = worker
        .join()
        .map_err(|_| anyhow::anyhow!("baseline thread"))??;
    Ok(sched
        .iter()
        .filter_map(|(s, at)| {
            arrivals
                .get(*s as usize)
                .copied()
                .flatten()
                .map(|a| (a - at) as f64 * 1e-9)
        })
        .collect())
}
