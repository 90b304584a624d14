//! Benchmark 5b: the controller at scale without the plants' physics. A bench-side load
//! generator speaks the real wire protocol for N plant sessions (plant ids spread over 16
//! sockets; the controller keys sessions by (address, plant id)), stop-and-wait each, ticks
//! every T = 10 ms staggered over the period, so the controller sees the same ~100 N
//! sensor packets per second a fleet of real plants would send. This isolates what one
//! controller process can serve from what one load process can simulate. The verdict
//! judges the controller's `arrival_to_send` p99 (kernel arrival stamp to reply handed to
//! `sendmmsg`); its handling time and wake-up are printed beside it, the loop RTT the load
//! tool measured as the baseline.

use crate::util::{self, us, Row};
use proto::geom::{Command as Cmd, Pose};
use proto::wire::{self, Header, Packet, SensorPacket};
use shell::mmsg::{RecvBatch, SendBatch};
use std::net::UdpSocket;
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const SOCKETS: usize = 4;

/// The generator's pacing: it sends what is due in bursts this far apart (each socket's
/// share with one `sendmmsg`) and sleeps between them, so the controller meets about
/// `100 N * BURST` datagrams at once (10 at N = 1,000), not the whole period's.
const BURST: Duration = Duration::from_micros(100);

pub struct Load {
    pub sent: u64,
    pub answered: u64,
    pub loop_rtt: Vec<f64>,
}

/// Drive `n` synthetic plants at period `t` for `secs` against `to`: this thread sends
/// each plant's sample at its tick if the previous one was answered; one blocking
/// receiver thread per socket records the answers.
pub fn drive(to: std::net::SocketAddr, n: usize, t: f64, secs: f64) -> anyhow::Result<Load> {
    let socks: Vec<Arc<UdpSocket>> = (0..SOCKETS.min(n))
        .map(|_| {
            let s = UdpSocket::bind("127.0.0.1:0")?;
            crate::release::set_rcvbuf(&s, 4 << 20);
            s.set_read_timeout(Some(Duration::from_millis(200)))?;
            Ok(Arc::new(s))
        })
        .collect::<anyhow::Result<_>>()?;
    // answered[id] = the last sample seq of plant id that was answered.
    let answered: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(0)).collect());
    let stop = Arc::new(AtomicBool::new(false));
    let start = Instant::now();
    let readers: Vec<_> = socks
        .iter()
        .map(|s| {
            let (s, answered, stop) = (s.clone(), answered.clone(), stop.clone());
            std::thread::spawn(move || read_answers(&s, &answered, &stop, start))
        })
        .collect();
    let end = start + Duration::from_secs_f64(secs);
    let sent = send_ticks(&socks, to, &answered, (start, end), t);
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let mut load = Load {
        sent,
        answered: 0,
        loop_rtt: Vec::new(),
    };
    for r in readers {
        let (got, rtts) = r.join().map_err(|_| anyhow::anyhow!("reader thread"))?;
        load.answered += got;
        load.loop_rtt.extend(rtts);
    }
    Ok(load)
}

/// A receiver thread: every answer on `s` until `stop`, marked in `answered`; the answers
/// counted and their loop RTTs (s, on the clock started at `start`).
fn read_answers(
    s: &UdpSocket,
    answered: &[AtomicU64],
    stop: &AtomicBool,
    start: Instant,
) -> (u64, Vec<f64>) {
    let mut rtts = Vec::new();
    let mut got = 0u64;
    // Blocking recvmmsg: one wake-up takes every reply already queued.
    let mut rb = RecvBatch::new(64);
    while !stop.load(Ordering::Relaxed) {
        let Ok(n) = rb.recv_wait(s.as_raw_fd()) else {
            continue;
        };
        let now = start.elapsed().as_secs_f64();
        for d in rb.iter().take(n) {
            let Ok(Packet::Control(c)) = wire::decode(d.bytes) else {
                continue;
            };
            if let Some(a) = answered.get(c.header.plant_id as usize) {
                if a.fetch_max(c.echo_sample_seq, Ordering::AcqRel) < c.echo_sample_seq {
                    got += 1;
                    let sent = c.echo_sample_time_ns as f64 * 1e-9;
                    rtts.push(now - sent);
                }
            }
        }
    }
    (got, rtts)
}

/// Each plant's sample at its tick (period `t`, the plants staggered over it) from
/// `start` to `end`, to `to`, when its previous one was answered: the samples the kernel
/// took.
fn send_ticks(
    socks: &[Arc<UdpSocket>],
    to: std::net::SocketAddr,
    answered: &[AtomicU64],
    (start, end): (Instant, Instant),
    t: f64,
) -> u64 {
    let n = answered.len();
    // Sleeps of BURST, not rounded up by the default 50 us timer slack.
    shell::sched::tight_timer_slack();
    let mut batches: Vec<SendBatch> = socks.iter().map(|_| SendBatch::new(64)).collect();
    let mut seqs = vec![0u64; n];
    let mut sent = 0u64;
    let mut buf = Vec::with_capacity(wire::MAX_DATAGRAM);
    let slot = t / n as f64;
    let mut k: u64 = 0;
    loop {
        let at = start + Duration::from_secs_f64(k as f64 * slot);
        if at >= end {
            break;
        }
        // Send in bursts [`BURST`] apart and sleep between them (a spinning generator
        // would take the core the controller needs).
        let now = Instant::now();
        if at > now + BURST {
            sent += flush(socks, &mut batches);
            std::thread::sleep(at - now);
        }
        let id = (k % n as u64) as usize;
        k += 1;
        if answered[id].load(Ordering::Acquire) != seqs[id] {
            continue;
        }
        seqs[id] += 1;
        let now_ns = (start.elapsed().as_secs_f64() * 1e9) as u64;
        buf.clear();
        wire::encode(&sample(id as u32, seqs[id], now_ns), &mut buf);
        let b = id % socks.len();
        if batches[b].is_full() {
            sent += flush(socks, &mut batches);
        }
        batches[b].push(&buf, to);
    }
    sent + flush(socks, &mut batches)
}

/// Plant `id`'s sample `seq`, taken and sent at `now_ns`: moving straight at 0.2 m/s.
fn sample(id: u32, seq: u64, now_ns: u64) -> Packet {
    Packet::Sensor(SensorPacket {
        header: Header {
            plant_id: id,
            epoch: 1,
            seq,
            send_time_ns: now_ns,
        },
        sample_seq: seq,
        sample_time_ns: now_ns,
        pose: Pose {
            x: 0.0,
            y: 0.0,
            phi: std::f64::consts::FRAC_PI_2,
        },
        applied_sample_seq: seq - 1,
        applied: Cmd::new(0.2, 0.0),
        wheel_speeds: [5.5, 5.5],
        rtt_sample_seq: seq - 1,
        last_rtt_s: 1e-4,
    })
}

/// Send every queued sample; the number the kernel took.
fn flush(socks: &[Arc<UdpSocket>], batches: &mut [SendBatch]) -> u64 {
    let mut sent = 0;
    for (s, b) in socks.iter().zip(batches.iter_mut()) {
        b.send_all(s.as_raw_fd(), |_, r| sent += r.is_ok() as u64);
    }
    sent
}

pub fn run(sizes: &[usize], secs: f64) -> anyhow::Result<Vec<Row>> {
    let dir = util::scratch("loadgen")?;
    let mut rows = Vec::new();
    let mut largest = 0;
    for &n in sizes {
        let rep = dir.join(format!("controller-{n}.json"));
        let c = util::fleet_controller(n, &rep);
        let mut ctrl = util::spawn_server(c)?;
        let load = drive(ctrl.addr, n, 0.010, secs)?;
        util::terminate(&mut ctrl.child)?;
        let r = util::read_json(&rep)?;
        let times = util::ControllerTimes::from_report(&r);
        let p99 = times.arrival_p99;
        let lost = load.sent - load.answered;
        let rate = load.sent as f64 / secs;
        let holds = p99 <= 200e-6 && lost == 0 && rate >= 0.9 * 100.0 * n as f64;
        if holds {
            largest = largest.max(n);
        }
        rows.push(
            Row::new(
                &format!(
                    "5b. controller, N = {n} synthetic plants (bench load tool): arrival-to-send \
                     p99 (kernel arrival stamp to reply sent)"
                ),
                "<= 200 us, no loss",
                format!(
                    "{}, {rate:.0} pkt/s (of {}), {lost} lost",
                    times.describe(),
                    100 * n
                ),
                format!("loop RTT p50 {}", us(util::quantile(&load.loop_rtt, 0.5))),
            )
            .pass(holds),
        );
    }
    rows.push(
        Row::new(
            "5b. controller: largest N that holds (synthetic load)",
            ">= 1000",
            format!("{largest} (of {sizes:?})"),
            String::new(),
        )
        .pass(largest >= 1000),
    );
    Ok(rows)
}
