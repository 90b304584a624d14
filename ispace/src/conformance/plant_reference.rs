//! The cases of kind 3, the reference packet (`docs/PROTOCOL.md` §19), on the plant side:
//! a plant tracking plans (the scenario's middleware `stream`) applies a plan answering
//! its outstanding sample, and drops malformed reference packets without effect.

use super::link::ms;
use super::plant::{Controller, Sample, BAD, SAMPLE_WAIT};
use proto::auth::{self, Key};
use proto::geom::{Command, Pose};
use proto::wire::{self, Packet, Plan, ReferencePacket, ReferencePoint, MAX_REFERENCE_POINTS};

/// The plan's feed-forward: straight ahead at 0.1 m/s.
const FEED_FORWARD: Command = Command { v: 0.1, omega: 0.0 };
/// The answer's command for now, what a plant ignoring the plan would apply: a turn in
/// place, told apart from [`FEED_FORWARD`] by its speeds and by the robot's motion.
const FOR_NOW: Command = Command { v: 0.0, omega: 0.5 };
/// Time between the plan's points (ns): 60 points, 1.18 s.
const SPACING_NS: u32 = 20_000_000;
/// How long the robot is watched along the plan (ns): within the plan, and within the
/// default watchdog (1 s, §11.4) of the plan's arrival.
const WATCH_NS: u64 = 600_000_000;

/// A reference packet answering `to`: its answer with `now`, and a plan of
/// [`MAX_REFERENCE_POINTS`] points from `to`'s pose straight ahead along its heading at
/// `ff`'s speed, from the sample's instant.
fn plan_for(c: &mut Controller, to: &Sample, now: Command, ff: Command) -> ReferencePacket {
    let answer = c.answer(to, now, 0);
    let p0 = to.p.pose;
    let mut plan = Plan::new(0, SPACING_NS);
    for i in 0..MAX_REFERENCE_POINTS {
        let d = ff.v * i as f64 * SPACING_NS as f64 * 1e-9;
        let pose = Pose::new(p0.x + d * p0.phi.cos(), p0.y + d * p0.phi.sin(), p0.phi);
        plan.push(ReferencePoint::new(pose, ff));
    }
    ReferencePacket { answer, plan }
}

/// How far `b` is ahead of `a` along `a`'s heading (m).
fn ahead(a: Pose, b: Pose) -> f64 {
    (b.x - a.x) * a.phi.cos() + (b.y - a.y) * a.phi.sin()
}

/// §19.3: a reference packet answering the outstanding sample takes effect: the sample it
/// releases reports it applied, with the plan's feed-forward (the robot is on the plan),
/// and the robot then drives along the plan while the plant resends.
pub(super) fn applied(c: &mut Controller) -> Result<String, String> {
    let m = *c.log.last().ok_or("no sample")?;
    let x = plan_for(c, &m, FOR_NOW, FEED_FORWARD);
    let sent = c.link.send_bytes(&c.link.wire(&Packet::Reference(x)));
    let n = c.sample(SAMPLE_WAIT)?;
    let u = n.p.applied;
    if n.p.applied_sample_seq != m.p.sample_seq {
        return Err(format!(
            "sample {} applies the answer to {}, not the plan answering {}",
            n.p.sample_seq, n.p.applied_sample_seq, m.p.sample_seq
        ));
    }
    if (u.v - FEED_FORWARD.v).abs() > 0.03 || (u.omega - FEED_FORWARD.omega).abs() > 0.25 {
        return Err(format!(
            "sample {} applies ({:.3}, {:.3}), not the plan's feed-forward ({}, {}) (its \
             command for now: ({}, {}))",
            n.p.sample_seq,
            u.v,
            u.omega,
            FEED_FORWARD.v,
            FEED_FORWARD.omega,
            FOR_NOW.v,
            FOR_NOW.omega
        ));
    }
    // Unanswered, the plant resends at its timeout, tracking the plan meanwhile.
    let mut k = n;
    while k.p.sample_time_ns.saturating_sub(n.p.sample_time_ns) < WATCH_NS {
        k = c.sample(SAMPLE_WAIT)?;
        if k.p.applied_sample_seq != m.p.sample_seq {
            return Err(format!(
                "resent sample {} applies the answer to {}, not the plan",
                k.p.sample_seq, k.p.applied_sample_seq
            ));
        }
    }
    let dt = k.p.sample_time_ns.saturating_sub(n.p.sample_time_ns) as f64 * 1e-9;
    let went = ahead(m.p.pose, k.p.pose) - ahead(m.p.pose, n.p.pose);
    if went < 0.5 * FEED_FORWARD.v * dt || went > FEED_FORWARD.v * dt + 0.05 {
        return Err(format!(
            "the robot went {went:.3} m along the plan in {dt:.3} s (plan: {:.3} m)",
            FEED_FORWARD.v * dt
        ));
    }
    Ok(format!(
        "sample {} released {} after the plan, applies ({:.3}, {:.3}); {went:.3} m along \
         the plan in the next {dt:.3} s",
        n.p.sample_seq,
        ms(n.at.saturating_duration_since(sent)),
        u.v,
        u.omega
    ))
}

/// The malformed reference packets of §19.2, answering the outstanding sample with
/// [`BAD`] as command and feed-forward.
pub(super) fn malformed(c: &mut Controller) -> Result<Vec<(&'static str, Vec<u8>)>, String> {
    let m = *c.log.last().ok_or("no sample")?;
    let good = plan_for(c, &m, BAD, BAD);
    Ok(broken_plans(&good, c.link.key()))
}

/// `good` broken three ways, sealed with `key` if any: a `count` one above the points the
/// length holds, a non-finite point, a zero spacing.
fn broken_plans(good: &ReferencePacket, key: Option<&Key>) -> Vec<(&'static str, Vec<u8>)> {
    let wire_of = |p: &ReferencePacket, count: Option<u16>| {
        let mut b = Vec::new();
        wire::encode(&Packet::Reference(*p), &mut b);
        if let Some(n) = count {
            b[95..97].copy_from_slice(&n.to_le_bytes());
        }
        if let Some(k) = key {
            auth::seal(k, &mut b);
        }
        b
    };
    let with = |spacing_ns: u32, nan_at: Option<usize>| {
        let mut p = *good;
        p.plan = Plan::new(good.plan.start_ns, spacing_ns);
        for (i, q) in good.plan.points().iter().enumerate() {
            let mut q = *q;
            if Some(i) == nan_at {
                q.x = f32::NAN;
            }
            p.plan.push(q);
        }
        p
    };
    vec![
        (
            "count vs length",
            wire_of(good, Some(good.plan.len() as u16 + 1)),
        ),
        (
            "a NaN point",
            wire_of(&with(good.plan.spacing_ns, Some(1)), None),
        ),
        ("spacing 0", wire_of(&with(0, None), None)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::wire::vectors::example_control;
    use proto::wire::DecodeError;

    #[test]
    fn each_broken_plan_is_dropped_for_its_reason() {
        let mut plan = Plan::new(0, SPACING_NS);
        for _ in 0..3 {
            plan.push(ReferencePoint::new(Pose::new(1.0, 2.0, 0.5), FEED_FORWARD));
        }
        let good = ReferencePacket {
            answer: example_control(),
            plan,
        };
        let mut b = Vec::new();
        wire::encode(&Packet::Reference(good), &mut b);
        assert_eq!(wire::decode(&b), Ok(Packet::Reference(good)));
        let got: Vec<_> = broken_plans(&good, None)
            .into_iter()
            .map(|(what, b)| (what, wire::decode(&b).err()))
            .collect();
        assert_eq!(
            got,
            [
                ("count vs length", Some(DecodeError::BadLength)),
                ("a NaN point", Some(DecodeError::NonFinite)),
                ("spacing 0", Some(DecodeError::OutOfRange)),
            ]
        );
    }
}
