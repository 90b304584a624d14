//! One decision of the controller core per compensator, in-process: every compensator of
//! the registry (`MiddlewareKind::all()`) serves `sessions` sessions round robin (as the
//! fleet's controller does), each sample decoded, decided, encoded and drained, timed one
//! by one. Baselines in the same run, interleaved with the compensators so the same load
//! falls on each: the wire alone (decode the sensor packet, encode the reply) and one
//! loopback `sendto` of a reply (what the controller's `handling` figure adds to the core:
//! it runs to the `sendmmsg`).

use crate::util::{self, us, Row};
use common::controller_core::{ControllerConfig, ControllerCore, TrackerKind};
use common::gsm::GsmConfig;
use common::middleware::MiddlewareSpec;
use common::path::Path;
use common::scenario::MiddlewareKind;
use common::tracker::QcParams;
use common::ugv::UgvParams;
use proto::geom::Command;
use proto::wire::{self, ControlPacket, Packet, SensorPacket};
use std::net::UdpSocket;
use std::sync::Arc;
use std::time::Instant;

/// The handling target of the GSM (p50, s): the fleet's figure, here without the send.
const GSM_TARGET: f64 = 3e-6;

/// A controller core of `kind` on `turn90` (QC, chapter 5's gains) with room for `sessions`
/// sessions and 16 more.
pub(crate) fn core(kind: MiddlewareKind, sessions: usize) -> anyhow::Result<ControllerCore<u32>> {
    let robot = UgvParams::ana2();
    Ok(ControllerCore::new(ControllerConfig {
        path: Arc::new(Path::builtin("turn90")?),
        tracker: TrackerKind::Qc(QcParams::chapter5()),
        gsm: GsmConfig::preset(kind.gsm_preset())?,
        middleware: MiddlewareSpec::new(kind),
        drive: common::ugv::DiffDrive::of(&robot),
        goal_radius: 0.05,
        max_sessions: sessions + 16,
        session_idle: 30.0,
        limits: Default::default(),
    }))
}

/// Sample `k` (from 1) of plant `id`: moving along x at 0.3 m/s at T = 10 ms, stop-and-wait
/// (the previous sample's command applied, its RTT 50 ms reported).
fn sample(id: u32, k: u64) -> SensorPacket {
    wire::samples::moving(id, k, if k > 1 { 0.05 } else { 0.0 })
}

/// The samples of `sessions` plants over `rounds` rounds, encoded, in arrival order.
fn traffic(sessions: usize, rounds: u64) -> Vec<(u32, Vec<u8>)> {
    let mut out = Vec::with_capacity(sessions * rounds as usize);
    for k in 1..=rounds {
        for id in 0..sessions as u32 {
            let mut buf = Vec::new();
            wire::encode(&Packet::Sensor(sample(id, k)), &mut buf);
            out.push((id, buf));
        }
    }
    out
}

/// Each decision's time (s) of `kind` over `traffic`, the first round (sessions opening)
/// left out.
fn decisions(kind: MiddlewareKind, sessions: usize, traffic: &[(u32, Vec<u8>)]) -> Vec<f64> {
    let Ok(mut c) = core(kind, sessions) else {
        return Vec::new();
    };
    let mut times = Vec::with_capacity(traffic.len());
    for (j, (id, bytes)) in traffic.iter().enumerate() {
        let now = (j / sessions + 1) as f64 * 0.01;
        let t0 = Instant::now();
        c.handle_datagram(now, *id, bytes);
        // As the controller does: the decision's time billed to its session's budget.
        c.charge(t0.elapsed().as_secs_f64());
        while let Some(r) = c.poll_transmit() {
            std::hint::black_box(r);
        }
        if j >= sessions {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    times
}

/// The wire alone: decode each sample, encode a reply to it.
fn wire_only(sessions: usize, traffic: &[(u32, Vec<u8>)]) -> Vec<f64> {
    let mut times = Vec::with_capacity(traffic.len());
    for (j, (_, bytes)) in traffic.iter().enumerate() {
        let t0 = Instant::now();
        if let Ok(Packet::Sensor(s)) = wire::decode(bytes) {
            let mut buf = Vec::with_capacity(wire::MAX_DATAGRAM);
            wire::encode(&Packet::Control(reply(&s)), &mut buf);
            std::hint::black_box(buf);
        }
        if j >= sessions {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    times
}

fn reply(s: &SensorPacket) -> ControlPacket {
    ControlPacket {
        header: s.header,
        echo_sample_seq: s.sample_seq,
        echo_sample_time_ns: s.sample_time_ns,
        cmd: Command::new(0.3, 0.0),
        ctrl_recv_ns: 1,
        ctrl_send_ns: 2,
        flags: 0,
    }
}

/// `n` loopback `sendto`s of a reply, each timed; the receiver drained between runs.
fn sends(n: usize) -> anyhow::Result<Vec<f64>> {
    let rx = UdpSocket::bind("127.0.0.1:0")?;
    rx.set_nonblocking(true)?;
    crate::release::set_rcvbuf(&rx, 8 << 20);
    let tx = UdpSocket::bind("127.0.0.1:0")?;
    let to = rx.local_addr()?;
    let mut buf = Vec::new();
    wire::encode(&Packet::Control(reply(&sample(1, 2))), &mut buf);
    let mut times = Vec::with_capacity(n);
    let mut sink = [0u8; 2048];
    for k in 0..n {
        let t0 = Instant::now();
        tx.send_to(&buf, to)?;
        times.push(t0.elapsed().as_secs_f64());
        if k % 256 == 255 {
            while rx.recv(&mut sink).is_ok() {}
        }
    }
    Ok(times)
}

fn p(v: &[f64], q: f64) -> f64 {
    util::quantile(v, q)
}

/// One row per compensator, then the send's: `sessions` sessions, `rounds` samples each,
/// `repeats` interleaved runs (the median run's p50 is reported).
pub fn run(sessions: usize, rounds: u64, repeats: usize) -> anyhow::Result<Vec<Row>> {
    let traffic = traffic(sessions, rounds.max(2));
    let kinds: Vec<MiddlewareKind> = MiddlewareKind::all().collect();
    // Per run: each compensator's times, the wire's, the send's.
    let mut p50s: Vec<Vec<f64>> = vec![Vec::new(); kinds.len() + 2];
    let mut tails: Vec<Vec<f64>> = vec![Vec::new(); kinds.len() + 2];
    for _ in 0..repeats.max(1) {
        for (i, k) in kinds.iter().enumerate() {
            let t = decisions(*k, sessions, &traffic);
            p50s[i].push(p(&t, 0.5));
            tails[i].push(p(&t, 0.99));
        }
        let w = wire_only(sessions, &traffic);
        p50s[kinds.len()].push(p(&w, 0.5));
        tails[kinds.len()].push(p(&w, 0.99));
        let s = sends(traffic.len().min(20_000))?;
        p50s[kinds.len() + 1].push(p(&s, 0.5));
        tails[kinds.len() + 1].push(p(&s, 0.99));
    }
    let med: Vec<f64> = p50s.iter().map(|v| p(v, 0.5)).collect();
    let tail: Vec<f64> = tails.iter().map(|v| p(v, 0.5)).collect();
    let (wire_p50, send_p50) = (med[kinds.len()], med[kinds.len() + 1]);
    let none = kinds
        .iter()
        .position(|k| *k == MiddlewareKind::NONE)
        .map_or(f64::NAN, |i| med[i]);
    let baseline = format!(
        "the wire alone (decode + encode): {}; none: {}",
        us(wire_p50),
        us(none)
    );
    let mut rows = Vec::new();
    for (i, k) in kinds.iter().enumerate() {
        let judged = *k == MiddlewareKind::GSM;
        let row = Row::new(
            &format!(
                "decision, in-process, {sessions} sessions: {} (p50 of the median of \
                 {repeats} runs)",
                k.as_str()
            ),
            if judged { "<= 3 us" } else { "-" },
            format!("p50 {} (p99 {})", us(med[i]), us(tail[i])),
            baseline.clone(),
        )
        .ratio(med[i] / wire_p50);
        rows.push(if judged {
            row.pass(med[i] <= GSM_TARGET)
        } else {
            row
        });
    }
    rows.push(
        Row::new(
            "decision: one loopback sendto of a reply (in the fleet's handling, not here)",
            "-",
            format!("p50 {} (p99 {})", us(send_p50), us(tail[kinds.len() + 1])),
            baseline,
        )
        .ratio(send_p50 / wire_p50),
    );
    Ok(rows)
}
