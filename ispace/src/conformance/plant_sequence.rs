//! The ordered case sequence of `ispace conformance plant` (docs/PROTOCOL.md §21): the
//! first sample, the loop's sampling, the answers a plant must refuse, authentication,
//! plans, numbering, the watchdog and the end of the run, each group one function over the
//! tester's controller ([`super::plant::Controller`]).

use super::case::{section as s, Report};
use super::craft;
use super::expect::Role;
use super::link::ms;
use super::plant::{spacing, Controller, Sample, BAD, FIRST_WAIT, MIN_RESEND, SAMPLE_WAIT};
use super::plant_cases as cases;
use super::plant_reference;
use common::path::Path;
use common::scenario::MiddlewareKind;
use proto::geom::Command;
use proto::wire::{ControlPacket, Packet};

/// The genuine answers' speeds: each one new (0.01 rad/s apart), so the plant's next
/// sample shows which it applied.
pub(super) struct Goods(u32);

impl Goods {
    pub(super) fn new() -> Goods {
        Goods(0)
    }

    pub(super) fn next(&mut self) -> Command {
        self.0 += 1;
        Command::new(0.0, 0.01 * f64::from(self.0))
    }
}

/// An answer with the refused speeds to the last sample (or `first`), changed by `f`.
fn bad_to(
    c: &mut Controller,
    first: &Sample,
    f: &dyn Fn(&mut ControlPacket),
) -> (Sample, ControlPacket) {
    let m = *c.log.last().unwrap_or(first);
    let mut x = c.answer(&m, BAD, 0);
    f(&mut x);
    (m, x)
}

/// `sample_seq.first` and `session.start`: the plant's first sample. `None` ends the run,
/// `r` then saying why (nothing arrived, or no session).
pub(super) fn first_sample(c: &mut Controller, r: &mut Report) -> Option<Sample> {
    let first = match c.sample(FIRST_WAIT) {
        Ok(f) => f,
        Err(e) if c.link.heard == 0 => {
            let at = c.link.local_addr();
            *r = Report::unreachable(
                Role::Plant,
                format!(
                    "nothing arrived at {at} ({e}): is the plant under test running, with \
                     --controller {at}?"
                ),
            );
            return None;
        }
        Err(e) => {
            r.check("session.start", s::SESSIONS, Err(e));
            return None;
        }
    };
    r.check("sample_seq.first", s::SAMPLING, {
        let n = first.p.sample_seq;
        if n == 1 {
            Ok("the first sample is numbered 1".into())
        } else {
            Err(format!("the first sample is numbered {n}, not 1"))
        }
    });
    r.check("session.start", s::SESSIONS, {
        let p = first.p;
        if p.applied_sample_seq != 0 || p.rtt_sample_seq != 0 {
            Err(format!(
                "first sample {} reports command {} and RTT {} before any answer",
                p.sample_seq, p.applied_sample_seq, p.rtt_sample_seq
            ))
        } else {
            Ok(format!(
                "plant {} epoch {}: sample {}, nothing applied yet",
                p.header.plant_id, p.header.epoch, p.sample_seq
            ))
        }
    });
    Some(first)
}

/// The loop's sampling: `periodic.sampling` in the periodic loop, `stop_and_wait` and
/// `resend` in the other. False when the plant stopped sending.
pub(super) fn sampling(
    c: &mut Controller,
    r: &mut Report,
    first: &Sample,
    periodic: Option<f64>,
) -> bool {
    if let Some(period) = periodic {
        r.not_applicable("stop_and_wait", s::SAMPLING, "the periodic loop (§11.5)");
        r.not_applicable(
            "resend",
            s::RESEND,
            "the periodic loop sends no resends (§11.5)",
        );
        let sampled = cases::periodic_sampling(c, first, period);
        r.check("periodic.sampling", s::LOOP_PERIODIC, sampled);
    } else {
        // Unanswered: the plant waits for its resend timeout, then sends a fresh sample.
        let resent = c.sample(SAMPLE_WAIT);
        let gap = resent.as_ref().map(|n| spacing(first, n));
        r.check(
            "stop_and_wait",
            s::SAMPLING,
            match &gap {
                Ok(g) if *g >= MIN_RESEND => {
                    Ok(format!("unanswered, the next sample came {} later", ms(*g)))
                }
                Ok(g) => Err(format!(
                    "a new sample {} after an unanswered one, before any resend timeout",
                    ms(*g)
                )),
                Err(e) => Err(format!("after an unanswered sample: {e}")),
            },
        );
        r.check(
            "resend",
            s::RESEND,
            match &resent {
                Ok(n)
                    if n.p.sample_seq > first.p.sample_seq
                        && n.p.sample_time_ns > first.p.sample_time_ns
                        && n.p.applied_sample_seq == 0 =>
                {
                    Ok(format!(
                        "fresh sample {} (was {}) after {}",
                        n.p.sample_seq,
                        first.p.sample_seq,
                        ms(n.at - first.at)
                    ))
                }
                Ok(n) => Err(format!(
                    "resent sample {} time {} after sample {} time {} (a resend is a fresh sample)",
                    n.p.sample_seq, n.p.sample_time_ns, first.p.sample_seq, first.p.sample_time_ns
                )),
                Err(e) => Err(e.clone()),
            },
        );
        if resent.is_err() {
            return false;
        }
        r.not_applicable(
            "periodic.sampling",
            s::LOOP_PERIODIC,
            "the stop-and-wait loop",
        );
    }
    true
}

/// `stale.command`, `duplicate.command`, `echo.*`, `epoch.wrong`, `plant_id.wrong`: the
/// answers a plant must refuse (§11, §12).
pub(super) fn refused_answers(
    c: &mut Controller,
    r: &mut Report,
    first: &Sample,
    periodic: Option<f64>,
    goods: &mut Goods,
) {
    {
        // An answer to a sample older than the one the held command answered: in the
        // stop-and-wait loop the sample before the outstanding one, in the periodic loop
        // the one before the held command's (§11.5: superseded).
        let held = c.log.last().map_or(0, |l| l.p.applied_sample_seq);
        let prev = match periodic {
            Some(_) => *c
                .log
                .iter()
                .find(|l| l.p.sample_seq + 1 == held)
                .unwrap_or(&c.log[0]),
            None => c.log[c.log.len() - 2],
        };
        let x = c.answer(&prev, BAD, 0);
        let b = c.link.wire(&Packet::Control(x));
        r.check(
            "stale.command",
            s::ACCEPT,
            c.refused(&b, goods.next()).map(|d| {
                format!(
                    "an answer to sample {} after one to a later sample: {d}",
                    prev.p.sample_seq
                )
            }),
        );
    }
    r.check(
        "duplicate.command",
        s::ACCEPT,
        match periodic {
            Some(_) => cases::duplicate_periodic(c, goods.next(), goods.next()),
            None => cases::duplicate(c, goods.next()),
        },
    );
    {
        let (_, x) = bad_to(c, first, &|x| x.echo_sample_time_ns += 1);
        let b = c.link.wire(&Packet::Control(x));
        r.check("echo.mismatch", s::ACCEPT, c.refused(&b, goods.next()));
    }
    {
        let (_, x) = bad_to(c, first, &|x| x.echo_sample_seq += 5);
        let b = c.link.wire(&Packet::Control(x));
        r.check(
            "echo.unknown_sample",
            s::ACCEPT,
            c.refused(&b, goods.next()),
        );
    }
    {
        let (_, x) = bad_to(c, first, &|x| {
            x.header.epoch = x.header.epoch.wrapping_add(1)
        });
        let b = c.link.wire(&Packet::Control(x));
        r.check("epoch.wrong", s::SESSIONS, c.refused(&b, goods.next()));
    }
    {
        let (_, x) = bad_to(c, first, &|x| {
            x.header.plant_id = x.header.plant_id.wrapping_add(1)
        });
        let b = c.link.wire(&Packet::Control(x));
        r.check("plant_id.wrong", s::SESSIONS, c.refused(&b, goods.next()));
    }
}

/// Every malformed class of [`craft::CLASSES`] (§8, §16).
pub(super) fn malformed(c: &mut Controller, r: &mut Report, first: &Sample, goods: &mut Goods) {
    for id in craft::CLASSES {
        let (m, x) = bad_to(c, first, &|_| {});
        let section = if id == "malformed.bad_version" || id == "malformed.unknown_kind" {
            s::VERSIONS
        } else {
            s::CHECKS
        };
        match craft::malformed(id, &Packet::Control(x), &Packet::Sensor(m.p), c.link.key()) {
            Some(b) => {
                let good = goods.next();
                r.check(id, section, c.refused(&b, good));
            }
            None => r.not_applicable(id, section, "no such datagram"),
        }
    }
}

/// `auth.*`: unsealed, badly sealed and replayed answers to a keyed plant; a sealed one to
/// an unkeyed plant (§13).
pub(super) fn auth(c: &mut Controller, r: &mut Report, first: &Sample, goods: &mut Goods) {
    if let Some(key) = c.link.key().cloned() {
        let (_, x) = bad_to(c, first, &|_| {});
        let b = craft::unsealed(&Packet::Control(x));
        r.check("auth.unauthenticated", s::AUTH, c.refused(&b, goods.next()));
        let (_, x) = bad_to(c, first, &|_| {});
        let flipped = craft::flipped_tag(&Packet::Control(x), &key);
        let foreign = craft::foreign_tag(&Packet::Control(x));
        c.link.send_bytes(&flipped);
        r.check(
            "auth.bad_tag",
            s::AUTH,
            c.refused(&foreign, goods.next())
                .map(|d| format!("a flipped tag bit and another key's tag: {d}")),
        );
        let used = c.seq;
        let (_, x) = bad_to(c, first, &|x| x.header.seq = used);
        let b = c.link.wire(&Packet::Control(x));
        r.check(
            "auth.replay",
            s::REPLAY,
            c.refused(&b, goods.next())
                .map(|d| format!("header seq {used} reused: {d}")),
        );
        r.not_applicable("auth.sealed_without_key", s::AUTH, "the plant has a key");
    } else {
        for id in ["auth.unauthenticated", "auth.bad_tag"] {
            r.not_applicable(id, s::AUTH, "no --key-file");
        }
        r.not_applicable("auth.replay", s::REPLAY, "no --key-file");
        let (_, x) = bad_to(c, first, &|_| {});
        let b = craft::sealed_with_example_key(&Packet::Control(x));
        r.check(
            "auth.sealed_without_key",
            s::AUTH,
            c.refused(&b, goods.next()),
        );
    }
}

/// `reference.applied` (a plan-tracking plant) and `reference.malformed` (every plant).
pub(super) fn reference(
    c: &mut Controller,
    r: &mut Report,
    middleware: MiddlewareKind,
    goods: &mut Goods,
) {
    if middleware.tracks_plans() {
        r.check(
            "reference.applied",
            s::REFERENCE,
            plant_reference::applied(c),
        );
    } else {
        let why = format!("the scenario's middleware, {middleware}, sends no plans");
        r.not_applicable("reference.applied", s::REFERENCE, &why);
    }
    // Every plant drops a malformed kind 3, whether it tracks plans or not (§19.2).
    let refused = plant_reference::malformed(c).and_then(|bad| {
        let mut seen = Vec::new();
        for (what, b) in bad {
            let d = c
                .refused(&b, goods.next())
                .map_err(|e| format!("{what}: {e}"))?;
            seen.push(format!("{what}: {d}"));
        }
        Ok(seen.join("; "))
    });
    r.check("reference.malformed", s::REFERENCE, refused);
}

/// `header.seq`, `watchdog`, and the end of the run: `done.stop` (`FLAG_DONE`) or, with
/// `goal`, `goal`.
pub(super) fn end(c: &mut Controller, r: &mut Report, goal: Option<(&Path, f64)>) {
    r.check("header.seq", s::HEADER, cases::numbering(&c.log));
    r.check("watchdog", s::WATCHDOG, cases::watchdog(c));
    match goal {
        // The run ends at the goal, so FLAG_DONE cannot be tried after it.
        Some((path, radius)) => {
            r.not_applicable("done.stop", s::DONE, "--to-goal: the run ends at the goal");
            r.check("goal", s::DONE, super::plant_goal::goal(c, path, radius));
        }
        None => {
            r.check("done.stop", s::DONE, cases::done(c));
            r.not_applicable(
                "goal",
                s::DONE,
                "without --to-goal: the run ends with FLAG_DONE",
            );
        }
    }
}
