//! The proxy's delay law at scale: numbered datagrams at `rate`/s through the real
//! `netem-proxy --rtt builtin:ispace --split fraction:0.5` (half of each RTT on each
//! direction), half of them uplink from this process to an independent echo process
//! (`bench __law-echo`), which takes each one's kernel arrival stamp and sends it straight
//! back, so the other half crosses the proxy downlink to this process. Per direction:
//! - the one-way delays the datagrams met (kernel arrival stamp minus send instant, both
//!   on `CLOCK_MONOTONIC`) against the law's half-RTT, as the KS distance to as many
//!   draws of the law (another seed);
//! - the release error: arrival stamp minus the scheduled release `proxy epoch + t_s +
//!   delay_s` of the proxy's `--record` line of that datagram (the k-th `up` line is the
//!   k-th datagram sent; the k-th `down` line the k-th the echo sent), the epoch bounded
//!   from below as in `bench release`;
//! - the datagrams lost, beside the drops the proxy reports (the law asks for none).
//!
//! Baselines in the same run: the KS distance between two independent draws of the law of
//! the same size (what sampling alone gives), and one loopback hop without the proxy.

use crate::proxy_record;
use crate::release::set_rcvbuf;
use crate::util::{self, quantile, us, Row};
use anyhow::{bail, Context};
use common::rtt::{RttModel, RttSpec};
use shell::mmsg::{self, RecvBatch, SendBatch};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Share of each RTT on the uplink.
const SPLIT: f64 = 0.5;

/// Most datagrams per `sendmmsg` of the sender.
const BURST: usize = 16;

/// The sender's sleep between looks at what is due (us).
const PACE_US: u64 = 200;

/// Release queue of the proxy: room for the datagrams in flight at the rate (0.5 s of
/// them, beyond the law's largest half-RTT).
fn queue_for(rate: f64) -> usize {
    (rate * 0.5).max(4096.0) as usize
}

/// `bench __law-echo --count N`: print `listening on ADDR`, echo every datagram back to
/// its sender until N came or 3 s pass without one; then print `seq arrival_ns send_ns`
/// per datagram, in the order they were echoed, and `end`.
pub fn echo(count: usize) -> anyhow::Result<()> {
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    let fd = sock.as_raw_fd();
    mmsg::enable_timestamps(fd)?;
    big_rcvbuf(&sock);
    mmsg::set_recv_timeout(fd, Duration::from_millis(100))?;
    println!("listening on {}", sock.local_addr()?);
    std::io::stdout().flush()?;
    let off = util::realtime_minus_mono();
    let mut got: Vec<(u64, i128, i128)> = Vec::with_capacity(count);
    let mut rx = RecvBatch::new(64);
    let mut tx = SendBatch::new(64);
    let mut idle = Instant::now();
    while got.len() < count && idle.elapsed() < Duration::from_secs(3) {
        let Ok(n) = rx.recv_wait(fd) else {
            continue;
        };
        let first = got.len();
        for d in rx.iter().take(n) {
            let (Some(from), Some(seq)) = (d.from, seq_of(d.bytes)) else {
                continue;
            };
            let t = d.stamp_ns.map(|s| s - off).unwrap_or_else(util::mono_ns);
            if tx.push(d.bytes, from) {
                got.push((seq, t, 0));
            }
        }
        while tx.pending() > 0 {
            if tx.send(fd).is_err() && !mmsg::wait_writable(fd, 100) {
                break;
            }
        }
        let sent = util::mono_ns();
        for g in &mut got[first..] {
            g.2 = sent;
        }
        idle = Instant::now();
    }
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (s, a, t) in got {
        writeln!(out, "{s} {a} {t}")?;
    }
    writeln!(out, "end")?;
    Ok(())
}

/// A receive buffer for the proxy's bursts (a host stall releases many datagrams at
/// once): `SO_RCVBUFFORCE` beyond `net.core.rmem_max` where permitted (root), else the
/// capped `SO_RCVBUF`.
fn big_rcvbuf(sock: &impl AsRawFd) {
    let bytes: libc::c_int = 64 << 20;
    // SAFETY: a valid descriptor and a c_int of the size given.
    let rc = unsafe {
        libc::setsockopt(
            sock.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUFFORCE,
            (&bytes as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        set_rcvbuf(sock, bytes);
    }
}

fn seq_of(b: &[u8]) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(..8)?.try_into().ok()?))
}

/// One echoed datagram: its seq, its arrival at the echo and the echo's send (mono ns).
type Echoed = (u64, i128, i128);

fn collect(r: util::Server) -> anyhow::Result<Vec<Echoed>> {
    let mut out = Vec::new();
    r.lines_until_end(|line| {
        let mut it = line.split_whitespace();
        let mut next = || -> anyhow::Result<&str> { it.next().context("short line") };
        out.push((next()?.parse()?, next()?.parse()?, next()?.parse()?));
        Ok(())
    })?;
    Ok(out)
}

/// Send `n` numbered datagrams at `rate`/s to `to` from `sock` (at most [`BURST`] per call),
/// while a thread takes what comes back (kernel stamps, mono ns): (send instants,
/// arrivals by seq).
fn drive(
    sock: UdpSocket,
    to: SocketAddr,
    n: usize,
    rate: f64,
) -> anyhow::Result<(Vec<i128>, Vec<Option<i128>>)> {
    let rfd = sock.try_clone()?;
    mmsg::enable_timestamps(rfd.as_raw_fd())?;
    big_rcvbuf(&rfd);
    mmsg::set_recv_timeout(rfd.as_raw_fd(), Duration::from_millis(100))?;
    let stop = Arc::new(AtomicBool::new(false));
    let st = stop.clone();
    let off = util::realtime_minus_mono();
    let reader = std::thread::spawn(move || {
        let mut back: Vec<Option<i128>> = vec![None; n];
        let mut rx = RecvBatch::new(64);
        let mut idle = Instant::now();
        while !(st.load(Ordering::Relaxed) && idle.elapsed() > Duration::from_secs(1)) {
            let Ok(k) = rx.recv_wait(rfd.as_raw_fd()) else {
                continue;
            };
            for d in rx.iter().take(k) {
                if let Some(slot) = seq_of(d.bytes).and_then(|s| back.get_mut(s as usize)) {
                    *slot = Some(d.stamp_ns.map(|s| s - off).unwrap_or_else(util::mono_ns));
                }
            }
            idle = Instant::now();
        }
        back
    });
    let fd = sock.as_raw_fd();
    let mut tx = SendBatch::new(BURST);
    let mut sent = Vec::with_capacity(n);
    let mut payload = [0u8; 64];
    let start = Instant::now();
    let mut k = 0;
    while k < n {
        // What is due by now leaves in sendmmsg calls of BURST; then a short sleep, so
        // the sender does not spin a core the proxy and the echo need.
        let due = ((start.elapsed().as_secs_f64() * rate) as usize + 1).min(n);
        while k < due {
            let m = BURST.min(due - k);
            for j in 0..m {
                payload[..8].copy_from_slice(&((k + j) as u64).to_le_bytes());
                tx.push(&payload, to);
            }
            let t = util::mono_ns();
            while tx.pending() > 0 {
                if tx.send(fd).is_err() && !mmsg::wait_writable(fd, 100) {
                    break;
                }
            }
            sent.extend(std::iter::repeat_n(t, m));
            k += m;
        }
        std::thread::sleep(Duration::from_micros(PACE_US));
    }
    // Everything is back within the law's largest RTT (under 1 s) plus the reader's 1 s.
    std::thread::sleep(Duration::from_secs(1));
    stop.store(true, Ordering::Relaxed);
    let back = reader
        .join()
        .map_err(|_| anyhow::anyhow!("reader thread"))?;
    Ok((sent, back))
}

/// Two-sample Kolmogorov-Smirnov distance.
fn ks2(a: &[f64], b: &[f64]) -> f64 {
    let sorted = |v: &[f64]| {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        s.sort_by(|x, y| x.total_cmp(y));
        s
    };
    let (a, b) = (sorted(a), sorted(b));
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / na - j as f64 / nb).abs());
    }
    d
}

/// `n` draws of the law's half-RTT (seed `seed`).
fn law_draws(n: usize, seed: u64) -> anyhow::Result<Vec<f64>> {
    let mut m = RttModel::new(&RttSpec::BuiltinIspace, None, seed, 0.0)?;
    Ok((0..n).map(|_| m.next_rtt() * SPLIT).collect())
}

/// `datagrams` through the proxy at `rate`/s in all, half each way.
pub fn run(datagrams: usize, rate: f64) -> anyhow::Result<Vec<Row>> {
    let n = (datagrams / 2).max(1);
    let dir = util::scratch("law")?;
    let echo = start_echo(n)?;
    let record = dir.join("record.csv");
    let report = dir.join("proxy.json");
    let mut c = proxy_record::ispace_proxy(echo.addr, 7, &record);
    c.args(["--split", &format!("fraction:{SPLIT}")])
        .args(["--queue", &queue_for(rate).to_string()])
        // The bench's one sender is one source far beyond a plant's rate: the per-source
        // limit is set to the whole offered rate (a second's worth at once), so the law is
        // the only thing that delays or drops.
        .args(["--max-rate-per-source", &format!("{rate:.0}")])
        .arg("--report-json")
        .arg(&report);
    let mut proxy = util::spawn_server(c)?;
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    let (sent, back) = drive(sock, proxy.addr, n, rate / 2.0)?;
    let echoed = collect(echo)?;
    util::terminate(&mut proxy.child)?;
    let text = std::fs::read_to_string(&record)?;
    let (up, down) = measure(&text, &sent, &back, &echoed, n)?;
    let rep = util::read_json(&report)?;
    let forwarded = |d: &str| rep[d]["forwarded"].as_u64().unwrap_or(0);
    // How long the datapath did not spin, near the kernel's real-time allowance (the
    // host's setting beside it: with throttling off it always spins).
    let allowance = match shell::rt_budget::RtBudget::kernel_allowance() {
        Some((share, period)) => format!("{:.0} % of each {period} s", share * 100.0),
        None => "no real-time throttling".into(),
    };
    let drops = format!(
        "up {} / down {}; forwarded {} / {}; datapath not spinning {:.1} of {:.1} s \
         (kernel real-time allowance: {allowance})",
        rep["up"]["dropped"],
        rep["down"]["dropped"],
        forwarded("up"),
        forwarded("down"),
        rep["spin_off_s"].as_f64().unwrap_or(0.0),
        rep["duration_s"].as_f64().unwrap_or(0.0),
    );
    if up.lines == 0 {
        bail!("the proxy recorded no uplink datagram");
    }
    // Baselines: two independent draws of the law, and one hop without the proxy.
    let law = law_draws(n, 11)?;
    let law_again = law_draws(n, 12)?;
    let base = Baselines {
        ks_floor: ks2(&law, &law_again),
        law,
        hop: hop(rate / 2.0, n.min(50_000))?,
    };
    let mut rows = Vec::new();
    for (name, d) in [("up", &up), ("down", &down)] {
        rows.extend(direction_rows(name, d, &base, rate, n, &drops));
    }
    Ok(rows)
}

/// One direction's figures: the one-way delays and release errors (s), the datagrams
/// offered to it and lost, and the proxy's record lines of it.
struct Direction {
    delays: Vec<f64>,
    err: Vec<f64>,
    offered: usize,
    lost: usize,
    lines: usize,
}

/// What a direction is judged against: draws of the law, the KS distance of two such
/// draws, and one loopback hop's one-way times (s).
struct Baselines {
    law: Vec<f64>,
    ks_floor: f64,
    hop: Vec<f64>,
}

/// Both directions from the proxy's trace `text`, the send instants `sent` of the `n`
/// datagrams, what came `back` by seq and what the echo took in and sent.
fn measure(
    text: &str,
    sent: &[i128],
    back: &[Option<i128>],
    echoed: &[Echoed],
    n: usize,
) -> anyhow::Result<(Direction, Direction)> {
    let at = |r: &proxy_record::Recorded| (r.t_s, r.delay_s);
    let up_lines: Vec<(f64, f64)> = proxy_record::lines(text, "up")?.iter().map(at).collect();
    let down_lines: Vec<(f64, f64)> = proxy_record::lines(text, "down")?.iter().map(at).collect();
    // Per direction: one-way delays and release errors (s).
    let mut up_delay = Vec::with_capacity(n);
    let mut down_delay = Vec::with_capacity(n);
    let mut up_err = Vec::with_capacity(n);
    let mut down_err = Vec::with_capacity(n);
    // The proxy records the datagrams it took in, in the order it took them in; the
    // k-th `up` line is the k-th datagram sent only if it took in every one. Paired by
    // [`pair`], or not at all: then the release error is not measured.
    let at_echo = by_seq(echoed, n);
    let up_pairs = pair(&up_lines, (0..n).map(|k| at_echo[k].is_some()));
    let epoch = up_pairs.as_ref().and_then(|p| {
        p.iter()
            .map(|&(k, (t, _))| sent[k] - (t * 1e9).round() as i128)
            .max()
    });
    let release = |e: i128, (t, d): (f64, f64)| e + ((t + d) * 1e9).round() as i128;
    for (k, s) in sent.iter().enumerate() {
        if let Some((arrival, _)) = at_echo[k] {
            up_delay.push((arrival - s) as f64 * 1e-9);
        }
    }
    let back_of = |k: usize| back.get(echoed[k].0 as usize).copied().flatten();
    for (k, &(_, _, echo_sent)) in echoed.iter().enumerate() {
        if let Some(a) = back_of(k) {
            down_delay.push((a - echo_sent) as f64 * 1e-9);
        }
    }
    let down_pairs = pair(&down_lines, (0..echoed.len()).map(|k| back_of(k).is_some()));
    if let (Some(e), Some(p)) = (epoch, &up_pairs) {
        for &(k, l) in p {
            if let Some((arrival, _)) = at_echo[k] {
                up_err.push((arrival - release(e, l)) as f64 * 1e-9);
            }
        }
    }
    if let (Some(e), Some(p)) = (epoch, &down_pairs) {
        for &(k, l) in p {
            if let Some(a) = back_of(k) {
                down_err.push((a - release(e, l)) as f64 * 1e-9);
            }
        }
    }
    let up = Direction {
        lost: n - up_delay.len(),
        delays: up_delay,
        err: up_err,
        offered: n,
        lines: up_lines.len(),
    };
    let down = Direction {
        lost: echoed.len() - down_delay.len(),
        delays: down_delay,
        err: down_err,
        offered: echoed.len(),
        lines: down_lines.len(),
    };
    Ok((up, down))
}

/// The two rows of direction `name`: the KS distance to the law, and the release error.
fn direction_rows(
    name: &str,
    d: &Direction,
    base: &Baselines,
    offered: f64,
    n: usize,
    drops: &str,
) -> [Row; 2] {
    let (delays, err, lost, lines) = (&d.delays, &d.err, d.lost, d.lines);
    let ks_floor = base.ks_floor;
    let hop = &base.hop;
    let ks = ks2(delays, &base.law);
    let (p50, p99) = (quantile(err, 0.5), quantile(err, 0.99));
    let measured = if err.is_empty() {
        format!(
            "- (not measured: {lines} record lines pair neither with the datagrams \
             sent nor with those that arrived)"
        )
    } else {
        format!(
            "{} (p50 {}, max {})",
            us(p99),
            us(p50),
            us(err.iter().copied().fold(f64::NAN, f64::max))
        )
    };
    [
        Row::new(
            &format!(
                "proxy law at {:.0} datagrams/s ({} each way), {name}: KS(one-way \
                 delays, the law's half-RTT)",
                offered, n
            ),
            "<= 0.01",
            format!(
                "{ks:.4} over {} datagrams ({lines} recorded by the proxy)",
                delays.len()
            ),
            format!("two draws of the law, {n} each: {ks_floor:.4}"),
        )
        .ratio(ks / ks_floor)
        .pass(ks <= 0.01 && lost == 0),
        Row::new(
            &format!("proxy law at {offered:.0} datagrams/s, {name}: release error p99 (independent receiver)"),
            "<= 100 us, no loss",
            format!(
                "{measured}, {lost} lost of {}, proxy drops {drops}",
                d.offered
            ),
            format!(
                "one loopback hop alone: p50 {} / p99 {}",
                us(quantile(hop, 0.5)),
                us(quantile(hop, 0.99))
            ),
        )
        .ratio(p99 / quantile(hop, 0.99))
        .pass(!err.is_empty() && p99 <= 100e-6 && lost == 0),
    ]
}

/// The echo's arrival and send instants by seq (`None`: it never came).
fn by_seq(echoed: &[Echoed], n: usize) -> Vec<Option<(i128, i128)>> {
    let mut v = vec![None; n];
    for &(seq, arrival, sent) in echoed {
        if let Some(slot) = v.get_mut(seq as usize) {
            *slot = Some((arrival, sent));
        }
    }
    v
}

/// Pairs the proxy's record `lines` of one direction (in the order it took the datagrams
/// in) with the datagrams offered to it (`arrived`: in the order sent, whether each reached
/// its receiver): one to one when the proxy recorded every datagram; else one to one with
/// those that arrived, when they are as many as the lines (each arrival crossed the proxy,
/// so it is one of the recorded datagrams, and order is kept on the one loopback path).
/// `None` when neither count matches: which line is which datagram is then unknown.
fn pair(
    lines: &[(f64, f64)],
    arrived: impl ExactSizeIterator<Item = bool>,
) -> Option<Vec<(usize, (f64, f64))>> {
    if lines.len() == arrived.len() {
        return Some(lines.iter().copied().enumerate().collect());
    }
    let got: Vec<usize> = arrived
        .enumerate()
        .filter_map(|(k, a)| a.then_some(k))
        .collect();
    (got.len() == lines.len()).then(|| got.into_iter().zip(lines.iter().copied()).collect())
}

fn start_echo(count: usize) -> anyhow::Result<util::Server> {
    let mut c = Command::new(std::env::current_exe()?);
    c.args(["__law-echo", "--count", &count.to_string()]);
    util::spawn_server(c)
}

/// One-way times (s) of `n` datagrams at `rate`/s straight to the echo, no proxy.
fn hop(rate: f64, n: usize) -> anyhow::Result<Vec<f64>> {
    let echo = start_echo(n)?;
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    let (sent, _) = drive(sock, echo.addr, n, rate)?;
    let echoed = collect(echo)?;
    Ok(echoed
        .iter()
        .filter_map(|&(s, a, _)| sent.get(s as usize).map(|t| (a - t) as f64 * 1e-9))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::pair;

    #[test]
    fn record_lines_pair_with_what_was_sent_or_with_what_arrived_or_not_at_all() {
        let lines = [(0.0, 0.1), (0.2, 0.3)];
        // Every datagram recorded: by position.
        let all = pair(&lines, [true, false].into_iter()).unwrap();
        assert_eq!(all.iter().map(|p| p.0).collect::<Vec<_>>(), [0, 1]);
        // The proxy dropped the middle one: the lines are the two that arrived.
        let some = pair(&lines, [true, false, true].into_iter()).unwrap();
        assert_eq!(some, vec![(0, (0.0, 0.1)), (2, (0.2, 0.3))]);
        // Neither count matches: unknown.
        assert!(pair(&lines, [true, false, false, false].into_iter()).is_none());
    }
}
