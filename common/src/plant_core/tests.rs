//! The session driving the simulated UGV: stop-and-wait, resends, the watchdog, stale and
//! forged commands, the end of a run, prestepping while idle.

use super::*;
use crate::path::Path;
use crate::ugv::UgvParams;
use proto::geom::Command;
use proto::wire::{self, ControlPacket, Header, Packet, SensorPacket};

fn plant() -> PlantCore {
    PlantCore::new(
        PlantConfig::default(),
        UgvParams::ana2(),
        Path::builtin("turn90").unwrap(),
    )
}

pub(super) fn sensor(bytes: &[u8]) -> SensorPacket {
    match wire::decode(bytes).unwrap() {
        Packet::Sensor(s) => s,
        other => panic!("{other:?}"),
    }
}

/// The controller's answer to `s`: `cmd` with `flags`, numbered by the sample.
pub(super) fn answer_to(s: &SensorPacket, cmd: Command, flags: u8) -> ControlPacket {
    ControlPacket {
        header: Header {
            plant_id: s.header.plant_id,
            epoch: s.header.epoch,
            seq: s.sample_seq,
            send_time_ns: 0,
        },
        echo_sample_seq: s.sample_seq,
        echo_sample_time_ns: s.sample_time_ns,
        cmd,
        ctrl_recv_ns: 0,
        ctrl_send_ns: 0,
        flags,
    }
}

/// `p` encoded.
pub(super) fn encoded(p: &Packet) -> Vec<u8> {
    let mut buf = Vec::new();
    wire::encode(p, &mut buf);
    buf
}

fn reply(s: &SensorPacket, v: f64) -> Vec<u8> {
    encoded(&Packet::Control(answer_to(s, Command::new(v, 0.0), 0)))
}

/// Drive a core through 2 s of ticks `late` after their instants, each sample answered
/// `rtt` later, calling `handle_idle` after every event when `idle`. Returns the rows.
fn drive(idle: bool, late: impl Fn(u64) -> f64, rtt: f64) -> Vec<TrajectoryRow> {
    let (rows, adopted) = drive_counting(idle, late, rtt);
    assert_eq!(adopted > 300, idle, "{adopted} ticks adopted the prestep");
    rows
}

fn drive_counting(idle: bool, late: impl Fn(u64) -> f64, rtt: f64) -> (Vec<TrajectoryRow>, u64) {
    let mut p = plant();
    let mut rows = Vec::new();
    let mut pending: Option<(f64, SensorPacket)> = None;
    for _ in 0..400 {
        let tick = p.poll_timeout().unwrap();
        let at = tick + late((tick / 0.01).round() as u64);
        if let Some((t, s)) = pending.take() {
            if t <= at {
                assert!(p.handle_datagram(t, &reply(&s, 0.1 + 0.05 * (s.sample_seq % 4) as f64)));
                if idle {
                    p.handle_idle();
                }
            } else {
                pending = Some((t, s));
            }
        }
        p.handle_timeout(at);
        if let Some(b) = p.poll_transmit() {
            pending = Some((at + rtt, sensor(&b)));
        }
        rows.extend(std::iter::from_fn(|| p.poll_row()));
        if idle {
            p.handle_idle();
        }
    }
    (rows, p.robot().prestepped())
}

#[test]
fn prestepping_while_idle_gives_the_same_trajectory() {
    // On time: the tick adopts the prestepped copy, integrated over the same interval:
    // identical.
    let on_time = |_| 0.0;
    let (a, b) = (drive(false, on_time, 0.037), drive(true, on_time, 0.037));
    // Debug text: bit-for-bit, with the NaN RTT of the rows before the first answer.
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    // Late ticks (as under tokio's timer): the copy covers up to the tick instant and the
    // rest is integrated at the tick, so only the sub-step tiling differs.
    let late = |k: u64| 1e-4 * ((k * 7919) % 13) as f64;
    let (a, b) = (drive(false, late, 0.0231), drive(true, late, 0.0231));
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .map(|(a, b)| (a.pose.x - b.pose.x).hypot(a.pose.y - b.pose.y))
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "largest position difference {worst} m");
    assert!(a.iter().zip(&b).all(|(a, b)| a.t == b.t && a.cmd == b.cmd));
}

#[test]
fn samples_at_tells_whether_a_tick_would_send() {
    let mut p = plant();
    assert!(p.samples_at(0.0), "nothing outstanding");
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    assert!(!p.samples_at(0.01), "waiting for the answer");
    assert!(p.samples_at(p.rto()), "the resend timeout has passed");
    assert!(p.handle_datagram(0.005, &reply(&s1, 0.1)));
    assert!(p.samples_at(0.01), "answered");
    p.handle_timeout(0.01);
    assert!(p.poll_transmit().is_some(), "and the tick did send");
}

#[test]
fn a_command_landing_after_the_prestep_is_not_lost() {
    let mut p = plant();
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    p.handle_idle();
    assert!(p.handle_datagram(0.004, &reply(&s1, 0.3)));
    p.handle_timeout(0.01);
    assert_eq!(p.robot().command(), Command::new(0.3, 0.0));
    let mut q = plant();
    q.handle_timeout(0.0);
    q.poll_transmit().unwrap();
    assert!(q.handle_datagram(0.004, &reply(&s1, 0.3)));
    q.handle_timeout(0.01);
    assert_eq!(p.robot().ugv().state, q.robot().ugv().state);
}

#[test]
fn stop_and_wait_sends_next_sample_at_the_first_tick_after_the_answer() {
    let mut p = plant();
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    assert_eq!(s1.sample_seq, 1);
    // Ticks while waiting send nothing.
    for k in 1..5 {
        p.handle_timeout(k as f64 * 0.01);
        assert!(p.poll_transmit().is_none());
    }
    assert!(p.handle_datagram(0.043, &reply(&s1, 0.2)));
    assert_eq!(p.robot().command(), Command::new(0.2, 0.0));
    assert_eq!(p.poll_timeout(), Some(0.05));
    p.handle_timeout(0.05);
    let s2 = sensor(&p.poll_transmit().unwrap());
    assert_eq!(s2.sample_seq, 2);
    assert_eq!(s2.applied_sample_seq, 1);
    assert_eq!(s2.rtt_sample_seq, 1);
    assert!((s2.last_rtt_s - 0.043).abs() < 1e-12);
}

/// An arrival instant before the core's clock (a clock conversion a few microseconds
/// off, or a late reading of a batch's stamps) lands the command at the core's clock:
/// the RTT is never negative, so the next sample passes the controller's validation.
#[test]
fn an_arrival_before_the_cores_clock_lands_at_it_with_a_non_negative_rtt() {
    let mut p = plant();
    p.handle_timeout(0.0);
    p.poll_transmit().unwrap();
    // Unanswered: the resend at 1.2 s is the sample the reply answers.
    p.handle_timeout(1.2);
    let s1 = sensor(&p.poll_transmit().unwrap());
    let t_sample = p.time();
    assert_eq!(t_sample, 1.2);
    assert!(p.handle_datagram(t_sample - 300e-6, &reply(&s1, 0.2)));
    assert_eq!(p.time(), t_sample);
    let next = p.poll_timeout().unwrap();
    p.handle_timeout(next);
    let s2 = sensor(&p.poll_transmit().unwrap());
    assert_eq!(s2.rtt_sample_seq, s1.sample_seq);
    assert_eq!(s2.last_rtt_s, 0.0);
    assert!(proto::wire::decode(&{
        let mut b = Vec::new();
        wire::encode(&Packet::Sensor(s2), &mut b);
        b
    })
    .is_ok());
}

#[test]
fn stale_duplicate_and_forged_commands_are_never_applied() {
    let mut p = plant();
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    let r1 = reply(&s1, 0.2);
    assert!(p.handle_datagram(0.02, &r1));
    // Duplicate.
    assert!(!p.handle_datagram(0.021, &r1));
    p.handle_timeout(0.03);
    let s2 = sensor(&p.poll_transmit().unwrap());
    // Forged echo time.
    let mut forged = s2;
    forged.sample_time_ns += 1;
    assert!(!p.handle_datagram(0.031, &reply(&forged, 0.9)));
    // A sample never sent.
    let mut future = s2;
    future.sample_seq = 99;
    assert!(!p.handle_datagram(0.032, &reply(&future, 0.9)));
    // Wrong epoch.
    let mut other = s2;
    other.header.epoch += 1;
    assert!(!p.handle_datagram(0.033, &reply(&other, 0.9)));
    // Garbage.
    assert!(!p.handle_datagram(0.034, b"garbage"));
    assert_eq!(p.robot().command(), Command::new(0.2, 0.0));
    assert!(p.handle_datagram(0.05, &reply(&s2, 0.3)));
    // The old answer again, after a newer one: stale.
    assert!(!p.handle_datagram(0.06, &r1));
    let c = p.counters();
    assert_eq!(c.commands_applied, 2);
    assert_eq!(c.drops.get("stale"), 2);
    assert_eq!(c.drops.get("echo_mismatch"), 1);
    assert_eq!(c.drops.get("unknown_sample"), 1);
    assert_eq!(c.drops.get("wrong_epoch"), 1);
    let s = p.summary();
    assert_eq!(s.dropped_stale, 2);
    assert_eq!(s.dropped_malformed, 1);
}

#[test]
fn resends_a_fresh_sample_after_the_timeout_and_watchdog_stops_the_robot() {
    let mut p = plant();
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    assert!(p.handle_datagram(0.01, &reply(&s1, 0.3)));
    // From now on nothing answers.
    let mut t = 0.01;
    let mut sent = vec![];
    while t < 2.5 {
        t = p.poll_timeout().unwrap();
        p.handle_timeout(t);
        while let Some(b) = p.poll_transmit() {
            sent.push(sensor(&b));
        }
    }
    // Initial RTO from one 10 ms RTT is clamped to rto_min (50 ms).
    assert!(sent.len() >= 10, "{} samples", sent.len());
    assert!(sent
        .windows(2)
        .all(|w| w[1].sample_seq == w[0].sample_seq + 1));
    assert!(p.counters().resends as usize >= sent.len() - 1);
    assert_eq!(p.robot().command(), Command::STOP);
    assert_eq!(p.counters().watchdog_stops, 1);
    // The robot really stops: it comes to rest.
    let v = p.robot().body_velocity().v;
    assert!(v.abs() < 0.01, "v = {v} after the watchdog");
}

#[test]
fn stop_ends_the_run_with_the_robot_stopped() {
    let mut p = plant();
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    p.handle_datagram(0.01, &reply(&s1, 0.3));
    p.stop(0.5);
    assert_eq!(p.robot().command(), Command::STOP);
    assert_eq!(p.finished().unwrap().why, FinishReason::Stopped);
    assert_eq!(p.poll_timeout(), None);
    // The log ends with the robot at rest, and the coast is reported.
    let last = std::iter::from_fn(|| p.poll_row()).last().unwrap();
    assert!(last.vel.v.abs() < 1e-3, "{last:?}");
    let s = p.summary();
    assert!(s.coast_m > 0.01 && s.coast_m < 0.2, "coast {}", s.coast_m);
    assert_eq!(s.j2, 0.5);
}

/// The playout buffer (`PlantMode::Hold`): a command that arrives early is held to its
/// instant (the plant wakes there) and applied there with that RTT; its arrival ends the
/// wait, so the next tick samples again (sample on arrival, apply at `t_k + D`); several
/// answers can be held at once, each to its own instant; a command later than the hold is
/// applied on arrival.
#[test]
fn the_playout_buffer_holds_early_commands_to_their_instant() {
    let cfg = PlantConfig {
        mode: PlantMode::Hold { delay: 1.5 },
        ..PlantConfig::default()
    };
    let mut p = PlantCore::new(cfg, UgvParams::ana2(), Path::builtin("turn90").unwrap());
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    let mut t = 0.01;
    while t < 0.095 {
        p.handle_timeout(t);
        assert!(p.poll_transmit().is_none(), "sent at {t} while waiting");
        t = p.poll_timeout().unwrap();
    }
    assert!(p.handle_datagram(0.095, &reply(&s1, 0.2)));
    assert_eq!(p.robot().command(), Command::STOP, "held, not applied");
    // A duplicate of the held answer is stale.
    assert!(!p.handle_datagram(0.096, &reply(&s1, 0.3)));
    assert_eq!(p.counters().drops.get("stale"), 1);
    // The next tick samples again, the first answer still held.
    p.handle_timeout(p.poll_timeout().unwrap());
    let s2 = sensor(&p.poll_transmit().unwrap());
    assert_eq!((s2.sample_seq, s2.applied_sample_seq), (2, 0));
    assert!(p.handle_datagram(0.2, &reply(&s2, 0.4)));
    let mut t = p.poll_timeout().unwrap();
    while t < 1.495 {
        p.handle_timeout(t);
        t = p.poll_timeout().unwrap();
    }
    assert_eq!(t, 1.5, "wakes at the first held instant");
    p.handle_timeout(t);
    assert_eq!(p.robot().command(), Command::new(0.2, 0.0));
    assert!((p.last_rtt().unwrap() - 1.5).abs() < 1e-12);
    while t < 1.6 - 1e-9 {
        p.handle_timeout(t);
        t = p.poll_timeout().unwrap();
    }
    p.handle_timeout(t);
    assert_eq!(
        p.robot().command(),
        Command::new(0.4, 0.0),
        "the second at its own"
    );
    // An answer 1.6 s late lands on arrival.
    let s3 = loop {
        p.handle_timeout(t);
        if let Some(b) = p.poll_transmit() {
            break sensor(&b);
        }
        t = p.poll_timeout().unwrap();
    };
    let late = s3.sample_time_ns as f64 * 1e-9 + 1.6;
    assert!(p.handle_datagram(late, &reply(&s3, 0.1)));
    assert_eq!(p.robot().command(), Command::new(0.1, 0.0));
    assert!((p.last_rtt().unwrap() - 1.6).abs() < 1e-9);
}

/// The periodic loop (docs/PROTOCOL.md §11.5): a sample at every tick whether or not the
/// last was answered, no resends, the newest command by its echo applied and an older one
/// that lands later dropped as `superseded`.
#[test]
fn the_periodic_loop_samples_every_tick_and_applies_the_newest_command() {
    let cfg = PlantConfig {
        loop_mode: LoopMode::Periodic,
        ..PlantConfig::default()
    };
    let mut p = PlantCore::new(cfg, UgvParams::ana2(), Path::builtin("turn90").unwrap());
    let mut samples = Vec::new();
    let mut t = 0.0;
    // 2 s without any answer: a sample every 10 ms, none a resend; the watchdog holds.
    while t < 2.0 - 1e-9 {
        p.handle_timeout(t);
        while let Some(b) = p.poll_transmit() {
            samples.push(sensor(&b));
        }
        t = p.poll_timeout().unwrap();
    }
    assert_eq!(samples.len(), 200);
    assert!(samples
        .windows(2)
        .all(|w| w[1].sample_seq == w[0].sample_seq + 1));
    assert_eq!(p.counters().resends, 0);
    // Answers to samples 150 and 149 arrive in that order: 150 applies, 149 is superseded;
    // a duplicate of 150 is stale.
    let (s149, s150) = (samples[148], samples[149]);
    assert!(p.handle_datagram(2.0, &reply(&s150, 0.2)));
    assert_eq!(p.robot().command(), Command::new(0.2, 0.0));
    assert!(!p.handle_datagram(2.001, &reply(&s149, 0.3)));
    assert!(!p.handle_datagram(2.002, &reply(&s150, 0.3)));
    assert_eq!(p.counters().drops.get("superseded"), 1);
    assert_eq!(p.counters().drops.get("stale"), 1);
    assert_eq!(p.robot().command(), Command::new(0.2, 0.0));
    // The next sample reports the applied one; a newer answer applies on arrival.
    p.handle_timeout(p.poll_timeout().unwrap());
    let next = sensor(&p.poll_transmit().unwrap());
    assert_eq!((next.applied_sample_seq, next.rtt_sample_seq), (150, 150));
    assert!(p.handle_datagram(2.02, &reply(&samples[199], 0.25)));
    assert_eq!(p.robot().command(), Command::new(0.25, 0.0));
    assert_eq!(p.summary().dropped_malformed, 0);
}
