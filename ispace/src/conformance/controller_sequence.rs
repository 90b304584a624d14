//! The ordered case sequence of `ispace conformance controller` (docs/PROTOCOL.md §21):
//! sessions and answers, freshness, epochs, plant ids and the malformed classes, each case
//! one function over the tester's plant ([`super::controller::Plant`]).

use super::case::{section as s, Report};
use super::controller::{wall_ns, Exchange, Plant, MAX_JUMP};
use super::craft;
use super::expect::Role;
use proto::wire::vectors::example_control;
use proto::wire::{self, Packet};

/// `session.start`: sample 1 of a fresh epoch, answered with a packet of its kind's
/// length (§6, §19.1), the length read before the answer is decoded. Returns the epoch;
/// the exchange joins `ex`.
pub(super) fn session_start(p: &mut Plant, r: &mut Report, ex: &mut Vec<Exchange>) -> u64 {
    let e1 = wall_ns();
    p.begin(1, e1);
    let first = p.next();
    r.check("session.start", s::SESSIONS, {
        // The length received, against the length its kind has (§6, §19.1), read before
        // the answer is decoded.
        let tag = if p.link.keyed() { 32 } else { 0 };
        p.last_len = None;
        let asked = p.ask(&first).map_err(|e| match p.last_len {
            Some(n)
                if n != wire::CONTROL_LEN + tag
                    && n.checked_sub(tag)
                        .and_then(wire::reference_points)
                        .is_none() =>
            {
                format!(
                    "answer of {n} bytes received, a control packet has {}, a reference \
                     packet 97 + 20 n: {e}",
                    wire::CONTROL_LEN + tag
                )
            }
            _ => e,
        });
        asked.and_then(|x| {
            let (kind, want) = match &x.reference {
                None => ("control", wire::CONTROL_LEN + tag),
                Some(r) => (
                    "reference",
                    wire::REFERENCE_HEAD_LEN + wire::REFERENCE_POINT_LEN * r.plan.len() + tag,
                ),
            };
            let got = x.bytes;
            ex.push(x);
            if got != want {
                return Err(format!(
                    "answer of {got} bytes received, a {kind} packet has {want}"
                ));
            }
            Ok(format!(
                "sample 1 of epoch {e1} answered with a {kind} packet of {got} bytes, reply seq {}",
                ex[0].answer.header.seq
            ))
        })
    });
    e1
}

/// `answer.echo`: five samples, each taken a microsecond before it is sent, answered with
/// its number and time echoed. Every answer joins `ex`, one that does not echo included.
pub(super) fn answer_echo(p: &mut Plant, ex: &mut Vec<Exchange>) -> Result<String, String> {
    let mut res = Ok(());
    for _ in 0..5 {
        // Taken a microsecond before it is sent, as a plant's reading may be: the echo
        // is the sample's time, not the header's send time.
        let mut q = p.next();
        q.sample_time_ns = q.header.send_time_ns.saturating_sub(1_000).max(1);
        match p.ask(&q) {
            Ok(x) => ex.push(x),
            Err(e) => {
                // An answer that does not echo is still an answer: the cases below
                // read its numbers and times; every sample is asked.
                ex.extend(p.unechoed.take());
                if res.is_ok() {
                    res = Err(e);
                }
            }
        }
    }
    res.map(|()| {
        format!(
            "{} samples, each answered with its number and time echoed",
            ex.len()
        )
    })
}

/// `answer.once`: no second answer to the samples of `ex`.
pub(super) fn answer_once(p: &mut Plant, ex: &[Exchange]) -> Result<String, String> {
    if ex.is_empty() {
        Err("no sample was answered".into())
    } else {
        match p.link.recv(p.link.silence()) {
            Some(x) => Err(format!("a second answer: {}", p.describe(&x.bytes))),
            None => Ok(format!(
                "{} samples, {} answers, none repeated",
                ex.len(),
                ex.len()
            )),
        }
    }
}

/// `resend.fresh_sample`, `stale.sample`, `duplicate.sample` and `stale.seq_jump`: what a
/// lost, stale, repeated or far-jumping sample gets (§11, §12.1).
pub(super) fn freshness_cases(p: &mut Plant, r: &mut Report) {
    r.check(
        "resend.fresh_sample",
        s::RESEND,
        (|| {
            let lost = p.next();
            p.ask(&lost)?; // its answer is "lost"
            p.sample_seq += 1; // and the next sample too
            let fresh = p.next();
            p.ask(&fresh).map_err(|e| {
                format!(
                    "after samples {} and {} were lost: {e}",
                    lost.sample_seq,
                    lost.sample_seq + 1
                )
            })?;
            Ok(format!(
                "after samples {} and {} were lost, sample {} answered",
                lost.sample_seq,
                lost.sample_seq + 1,
                fresh.sample_seq
            ))
        })(),
    );
    r.check("stale.sample", s::ANSWER, {
        let old = p.sample_seq - 1;
        let stale = p.sample_at(old, p.start);
        let b = p.link.wire(&Packet::Sensor(stale));
        let live = p.next();
        p.dropped(&b, &live)
            .map(|d| format!("sample {old} after {}: {d}", old + 1))
    });
    let last = p.next();
    let last_bytes = p.link.wire(&Packet::Sensor(last));
    r.check(
        "duplicate.sample",
        s::ANSWER,
        (|| {
            p.ask_bytes(&last, last_bytes.clone())?;
            let live = p.next();
            p.dropped(&last_bytes, &live)
                .map(|d| format!("the same datagram twice: {d}"))
        })(),
    );
    r.check("stale.seq_jump", s::ANSWER, {
        let far = p.sample_seq + MAX_JUMP + 1;
        let jump = p.sample_at(far, p.start);
        let b = p.link.wire(&Packet::Sensor(jump));
        let live = p.next();
        p.dropped(&b, &live)
            .map(|d| format!("sample_seq +{}: {d}", MAX_JUMP + 1))
    });
}

/// `epoch.new`, `epoch.old` and `session.plant_id`: sessions by (plant id, epoch) (§12).
pub(super) fn epoch_cases(p: &mut Plant, r: &mut Report, e1: u64) {
    let e1_next = p.sample_seq + 1;
    let e2 = e1 + 1_000;
    p.begin(1, e2);
    r.check("epoch.new", s::SESSIONS, {
        let q = p.next();
        p.ask(&q)
            .map(|_| format!("sample 1 of a new epoch {e2} answered in that epoch"))
            .map_err(|e| format!("sample 1 of a new epoch {e2}: {e}"))
    });
    r.check("epoch.old", s::SESSIONS, {
        p.epoch = e1;
        let old = p.sample_at(e1_next, p.start);
        p.epoch = e2;
        let b = p.link.wire(&Packet::Sensor(old));
        if p.link.keyed() {
            let live = p.next();
            p.dropped(&b, &live)
                .map(|d| format!("keyed, a sample of the older epoch: {d}"))
        } else {
            p.ask_bytes(&old, b).map(|_| {
                "unkeyed, a sample of the older epoch starts a new session: answered in it".into()
            })
        }
    });
    p.begin(1, e2 + 1_000);
    r.check(
        "session.plant_id",
        s::SESSIONS,
        (|| {
            let q = p.next();
            p.ask(&q)?;
            let epoch = p.epoch;
            let (keep_seq, keep_sample) = (p.sample_seq, p.plant_id);
            p.begin(keep_sample + 1, epoch);
            let other = p.next();
            p.ask(&other).map_err(|e| {
                format!(
                    "plant {} beside plant {keep_sample} on one address: {e}",
                    keep_sample + 1
                )
            })?;
            p.begin(keep_sample, epoch);
            p.sample_seq = keep_seq;
            let again = p.next();
            p.ask(&again)?;
            Ok(format!(
                "plant {} and plant {} on one address: separate sessions, both answered",
                keep_sample,
                keep_sample + 1
            ))
        })(),
    );
}

/// Every malformed class of [`craft::CLASSES`] (§8, §16).
pub(super) fn malformed_cases(p: &mut Plant, r: &mut Report) {
    // Every malformed class: the sample it breaks is then sent intact.
    for id in craft::CLASSES {
        let live = {
            let n = p.sample_seq + 1;
            p.sample_at(n, p.start)
        };
        let other = Packet::Control(example_control());
        let section = if id == "malformed.bad_version" || id == "malformed.unknown_kind" {
            s::VERSIONS
        } else {
            s::CHECKS
        };
        // No case where no sample can reach the class: a sensor packet of the right length
        // has no bits the codec rejects, so `malformed` has nothing to check here.
        if let Some(b) = craft::malformed(id, &Packet::Sensor(live), &other, p.link.key()) {
            p.sample_seq += 1;
            r.check(id, section, p.dropped(&b, &live));
        }
    }
}

/// The report when nothing ever came back: every case failed for one reason, said once.
pub(super) fn unreachable(p: &Plant) -> Option<Report> {
    if p.link.heard != 0 {
        return None;
    }
    // Every case failed for one reason: say it once.
    let at = p.link.peer().map_or("?".into(), |a| a.to_string());
    let strangers = match p.link.strangers {
        0 => String::new(),
        n => format!(" ({n} datagrams came from other addresses)"),
    };
    Some(Report::unreachable(
        Role::Controller,
        format!(
            "nothing answers at {at}: no datagram came back to {} samples{strangers}; is \
             the controller running and listening there, with the same --key-file?",
            p.seq
        ),
    ))
}
