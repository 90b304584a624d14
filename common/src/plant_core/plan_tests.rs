//! The plant tracking a reference packet's plan (`PlantConfig::track_plans`): it follows a
//! straight and a curved plan, stops past a plan's end, rejects plans answering stale or
//! unknown samples, lets the watchdog stop it, and a plant that does not track plans
//! applies the packet's command.

use super::tests::{answer_to, encoded as bytes, sensor};
use super::*;
use crate::path::Path;
use crate::ugv::UgvParams;
use proto::geom::{Command, Pose};
use proto::wire::{Packet, Plan, ReferencePacket, ReferencePoint, SensorPacket};

fn plant(track: bool, watchdog: f64) -> PlantCore {
    let cfg = PlantConfig {
        mode: if track {
            PlantMode::TrackPlans
        } else {
            PlantMode::Apply
        },
        watchdog,
        ..PlantConfig::default()
    };
    PlantCore::new(cfg, UgvParams::ana2(), Path::builtin("ispace").unwrap())
}

fn reference(s: &SensorPacket, plan: Plan) -> Vec<u8> {
    bytes(&Packet::Reference(ReferencePacket {
        answer: answer_to(s, Command::new(0.1, 0.0), 0),
        plan,
    }))
}

/// An arc at `v`, `omega` from `start`, a point every 50 ms from the sample for `secs`.
fn arc(start: Pose, v: f64, omega: f64, secs: f64) -> Plan {
    let mut plan = Plan::new(0, 50_000_000);
    let n = (secs / 0.05).round() as usize + 1;
    for i in 0..n {
        let t = i as f64 * 0.05;
        let phi = start.phi + omega * t;
        let (x, y) = if omega.abs() < 1e-9 {
            (
                start.x + v * t * start.phi.cos(),
                start.y + v * t * start.phi.sin(),
            )
        } else {
            let r = v / omega;
            (
                start.x + r * (phi.sin() - start.phi.sin()),
                start.y - r * (phi.cos() - start.phi.cos()),
            )
        };
        plan.push(ReferencePoint::new(
            Pose::new(x, y, phi),
            Command::new(v, omega),
        ));
    }
    plan
}

/// Tick until `until` (s); the first sample is returned.
fn run_until(p: &mut PlantCore, until: f64) -> Option<SensorPacket> {
    let mut first = None;
    while let Some(t) = p.poll_timeout().filter(|&t| t <= until) {
        p.handle_timeout(t);
        while let Some(b) = p.poll_transmit() {
            first.get_or_insert(sensor(&b));
        }
    }
    first
}

/// A plant with `plan` (built from the start pose) landing 100 ms after the first sample.
fn tracking(plan: impl Fn(Pose) -> Plan, watchdog: f64) -> (PlantCore, Pose) {
    let mut p = plant(true, watchdog);
    let start = p.path().start_pose();
    let s = run_until(&mut p, 0.0).expect("a first sample");
    run_until(&mut p, 0.095);
    assert!(p.handle_datagram(0.1, &reference(&s, plan(start))));
    (p, start)
}

fn distance(a: Pose, b: Pose) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}

#[test]
fn follows_a_straight_and_a_curved_plan() {
    for omega in [0.0, 0.6] {
        let (mut p, start) = tracking(|s| arc(s, 0.3, omega, 2.9), 10.0);
        run_until(&mut p, 2.5);
        let (want, _) = arc(start, 0.3, omega, 2.9).at(2.5).unwrap();
        let got = p.robot().pose();
        assert!(
            distance(got, want) < 0.01,
            "omega {omega}: {got:?} vs {want:?}"
        );
        assert!((got.phi - want.phi).abs() < 0.02, "omega {omega}");
        // On the plan the command is close to its feed-forward.
        let c = p.robot().command();
        assert!(
            (c.v - 0.3).abs() < 0.03 && (c.omega - omega).abs() < 0.1,
            "{c:?}"
        );
        assert_eq!(p.summary().plan_ends, 0);
    }
}

#[test]
fn stops_past_the_end_of_its_plan() {
    let (mut p, _) = tracking(|s| arc(s, 0.3, 0.0, 0.5), 10.0);
    run_until(&mut p, 0.45);
    assert!(p.plan().is_some());
    assert_ne!(p.robot().command(), Command::STOP);
    run_until(&mut p, 0.6);
    assert!(p.plan().is_none());
    assert_eq!(p.robot().command(), Command::STOP);
    assert_eq!(p.summary().plan_ends, 1);
}

#[test]
fn rejects_plans_answering_stale_or_unknown_samples() {
    let mut p = plant(true, 10.0);
    let start = p.path().start_pose();
    let s = run_until(&mut p, 0.0).unwrap();
    let mut unknown = s;
    unknown.sample_seq += 5;
    assert!(!p.handle_datagram(0.05, &reference(&unknown, arc(start, 0.3, 0.0, 1.0))));
    let mut mismatch = s;
    mismatch.sample_time_ns += 1;
    assert!(!p.handle_datagram(0.05, &reference(&mismatch, arc(start, 0.3, 0.0, 1.0))));
    assert!(p.plan().is_none());
    assert!(p.handle_datagram(0.1, &reference(&s, arc(start, 0.3, 0.0, 1.0))));
    // The same sample answered again (a duplicate or a second plan) is stale.
    assert!(!p.handle_datagram(0.2, &reference(&s, arc(start, 0.0, 0.0, 1.0))));
    let d = &p.counters().drops;
    assert_eq!(
        (
            d.get("unknown_sample"),
            d.get("echo_mismatch"),
            d.get("stale")
        ),
        (1, 1, 1)
    );
    assert_eq!(p.plan().map(|(_, plan)| plan.points()[1].v), Some(0.3));
}

#[test]
fn the_watchdog_stops_a_robot_on_a_long_plan() {
    let (mut p, _) = tracking(|s| arc(s, 0.3, 0.0, 2.9), 0.5);
    run_until(&mut p, 0.55);
    assert!(p.plan().is_some());
    run_until(&mut p, 0.7);
    assert!(p.plan().is_none());
    assert_eq!(p.robot().command(), Command::STOP);
    assert_eq!(p.summary().watchdog_stops, 1);
}

#[test]
fn a_control_packet_drops_the_plan() {
    let (mut p, _) = tracking(|s| arc(s, 0.3, 0.0, 2.9), 10.0);
    // The next sample leaves at the first tick after the plan landed.
    let mut next = None;
    while next.is_none() {
        let t = p.poll_timeout().unwrap();
        p.handle_timeout(t);
        next = p.poll_transmit().map(|b| sensor(&b));
    }
    let s = next.unwrap();
    let ctrl = bytes(&Packet::Control(answer_to(&s, Command::new(0.2, 0.0), 0)));
    assert!(p.handle_datagram(0.3, &ctrl));
    assert!(p.plan().is_none());
    assert_eq!(p.robot().command(), Command::new(0.2, 0.0));
}

#[test]
fn a_plant_not_tracking_plans_applies_the_command() {
    let mut p = plant(false, 10.0);
    let start = p.path().start_pose();
    let s = run_until(&mut p, 0.0).unwrap();
    assert!(p.handle_datagram(0.1, &reference(&s, arc(start, 0.3, 0.0, 2.0))));
    assert!(p.plan().is_none());
    assert_eq!(p.robot().command(), Command::new(0.1, 0.0));
}

/// §19.3: a reference packet with `FLAG_DONE` is applied as any command with it: the run
/// ends with the robot stopped, and its plan is not tracked.
#[test]
fn a_reference_packet_with_flag_done_ends_the_run_and_drops_its_plan() {
    let mut p = plant(true, 10.0);
    let start = p.path().start_pose();
    let s = run_until(&mut p, 0.0).unwrap();
    let done = bytes(&Packet::Reference(ReferencePacket {
        answer: answer_to(&s, Command::new(0.1, 0.0), proto::wire::FLAG_DONE),
        plan: arc(start, 0.3, 0.0, 2.0),
    }));
    assert!(p.handle_datagram(0.1, &done));
    assert!(p.plan().is_none());
    assert_eq!(p.robot().command(), Command::STOP);
    let f = p.finished().expect("the run ended");
    assert_eq!(f.why, FinishReason::ControllerDone);
    run_until(&mut p, 0.5);
    assert!(p.poll_transmit().is_none(), "a sample after FLAG_DONE");
}
