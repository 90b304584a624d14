//! The cases of `ispace conformance controller` that take several exchanges or look at
//! many answers: the test vectors, reply numbering, timestamps, authentication and
//! `FLAG_DONE`. The tester's plant and the case sequence are in [`super::controller`].

use super::case::{section as s, Report};
use super::controller::{wall_ns, Exchange, Plant};
use super::craft;
use super::link::Link;
use common::path::Path;
use proto::geom::{Command, Pose};
use proto::wire::vectors::{doc_vector, example_control, example_sensor, hex};
use proto::wire::{self, Packet, FLAG_DONE};

/// The three vectors of §17 through the tester's codec, then the sensor vector, as is (or
/// sealed with the key), sent to the controller.
pub(super) fn vectors(p: &mut Plant) -> Result<String, String> {
    let mut b = Vec::new();
    for (tag, pk) in [
        ("sensor", Packet::Sensor(example_sensor())),
        ("control", Packet::Control(example_control())),
    ] {
        wire::encode(&pk, &mut b);
        if doc_vector(tag) != Some(b.clone()) {
            return Err(format!(
                "the tester's codec does not give the {tag} vector: {}",
                hex(&b)
            ));
        }
    }
    let key = proto::auth::Key::new(wire::vectors::EXAMPLE_KEY).map_err(|e| e.to_string())?;
    proto::auth::seal(&key, &mut b);
    if doc_vector("control-auth") != Some(b.clone()) {
        return Err("the tester's codec does not give the control-auth vector".into());
    }
    let mut bytes = doc_vector("sensor").ok_or("no sensor vector in the document")?;
    if let Some(k) = p.link.key() {
        proto::auth::seal(k, &mut bytes);
    }
    let x = p
        .ask_bytes(&example_sensor(), bytes)
        .map_err(|e| format!("the sensor vector of §17 sent: {e}"))?;
    Ok(format!(
        "codec gives the 3 vectors; the sensor vector answered (reply seq {}, v {:.3})",
        x.answer.header.seq, x.answer.cmd.v
    ))
}

pub(super) fn reply_seqs(ex: &[Exchange]) -> Result<String, String> {
    let seqs: Vec<u64> = ex.iter().map(|x| x.answer.header.seq).collect();
    if seqs.len() < 2 {
        return Err(format!("too few answers to compare ({})", seqs.len()));
    }
    if seqs.windows(2).any(|w| w[1] <= w[0]) {
        return Err(format!("reply seqs not rising: {seqs:?}"));
    }
    Ok(format!("rising: {} .. {}", seqs[0], seqs[seqs.len() - 1]))
}

/// §13 on the answers: `t2 <= t3 = send_time_ns`, `t3 - t2` within the round trip the
/// tester saw, real processing time, and a clock in nanoseconds.
pub(super) fn timestamps(link: &Link, ex: &[Exchange]) -> Result<String, String> {
    if ex.len() < 2 {
        return Err(format!("too few answers to compare ({})", ex.len()));
    }
    let mut busy = 0;
    let mut max_proc = 0u64;
    for x in ex {
        let c = &x.answer;
        let rtt = link.ns(x.answered_at).saturating_sub(link.ns(x.sent_at));
        if c.header.send_time_ns != c.ctrl_send_ns {
            return Err(format!(
                "send_time_ns {} differs from ctrl_send_ns {}",
                c.header.send_time_ns, c.ctrl_send_ns
            ));
        }
        let proc = c.ctrl_send_ns - c.ctrl_recv_ns;
        if proc > rtt {
            return Err(format!(
                "t3 - t2 = {proc} ns exceeds the round trip seen, {rtt} ns"
            ));
        }
        busy += usize::from(proc > 0);
        max_proc = max_proc.max(proc);
    }
    if busy * 2 < ex.len() {
        return Err(format!(
            "t3 - t2 is 0 in {} of {} answers: ctrl_send_ns is not stamped as the reply leaves",
            ex.len() - busy,
            ex.len()
        ));
    }
    let (a, b) = (&ex[0], &ex[ex.len() - 1]);
    let theirs = b.answer.ctrl_recv_ns as i128 - a.answer.ctrl_recv_ns as i128;
    let ours = link.ns(b.sent_at) as i128 - link.ns(a.sent_at) as i128;
    let slack = (link.ns(a.answered_at) - link.ns(a.sent_at)) as i128
        + (link.ns(b.answered_at) - link.ns(b.sent_at)) as i128
        + 5_000_000;
    if (theirs - ours).abs() > slack {
        return Err(format!(
            "ctrl_recv_ns advanced {theirs} ns while the tester's samples were {ours} ns apart: not nanoseconds of one clock"
        ));
    }
    let mut procs: Vec<u64> = ex
        .iter()
        .map(|x| x.answer.ctrl_send_ns - x.answer.ctrl_recv_ns)
        .collect();
    procs.sort_unstable();
    Ok(format!(
        "t2 <= t3 = send_time_ns; t3 - t2 > 0 in {busy} of {}, median {:.1} us, at most {:.1} us, within each round trip",
        ex.len(),
        procs[procs.len() / 2] as f64 / 1e3,
        max_proc as f64 / 1e3
    ))
}

/// §9: unauthenticated packets, bad tags, replays (keyed); a sealed packet to a controller
/// without a key (unkeyed).
pub(super) fn auth_cases(p: &mut Plant, r: &mut Report) {
    let keyed = p.link.key().cloned();
    let Some(key) = keyed else {
        for id in ["auth.unauthenticated", "auth.bad_tag"] {
            r.not_applicable(id, s::AUTH, "no --key-file");
        }
        r.not_applicable("auth.replay", s::REPLAY, "no --key-file");
        let live = p.next();
        let b = craft::sealed_with_example_key(&Packet::Sensor(live));
        r.check("auth.sealed_without_key", s::AUTH, p.dropped(&b, &live));
        return;
    };
    let live = p.next();
    let b = craft::unsealed(&Packet::Sensor(live));
    r.check(
        "auth.unauthenticated",
        s::AUTH,
        p.dropped(&b, &live).map(|d| format!("a plain packet: {d}")),
    );
    r.check(
        "auth.bad_tag",
        s::AUTH,
        (|| {
            let live = p.next();
            let flipped = craft::flipped_tag(&Packet::Sensor(live), &key);
            let foreign = craft::foreign_tag(&Packet::Sensor(live));
            p.link.drain();
            p.link.send_bytes(&flipped);
            if let Some(x) = p.link.recv(p.link.silence()) {
                return Err(format!(
                    "a flipped tag bit answered: {}",
                    p.describe(&x.bytes)
                ));
            }
            p.dropped(&foreign, &live)
                .map(|d| format!("a flipped tag bit and another key's tag: {d}"))
        })(),
    );
    r.check(
        "auth.replay",
        s::REPLAY,
        (|| {
            let first = p.next();
            let x = p.ask(&first)?;
            // A fresh sample under a header seq already accepted.
            let mut again = p.next();
            again.header.seq = x.sent.header.seq;
            let b = p.link.wire(&Packet::Sensor(again));
            let live = p.sample_at(again.sample_seq, p.start);
            p.dropped(&b, &live)
                .map(|d| format!("header seq {} reused: {d}", first.header.seq))
        })(),
    );
    r.not_applicable(
        "auth.sealed_without_key",
        s::AUTH,
        "the controller has a key",
    );
}

/// §14: not done away from the goal; done, with zero speeds, at it, and again after.
pub(super) fn done_cases(p: &mut Plant, path: &Path, goal_radius: f64, r: &mut Report) {
    p.begin(1, wall_ns().max(p.epoch + 1_000));
    let [gx, gy] = path.end();
    let goal = Pose::new(gx, gy, path.end_heading());
    let far = !path.at_goal(p.start.x, p.start.y, goal_radius);
    r.check(
        "done.flag",
        s::DONE,
        (|| {
            if far {
                let q = p.next();
                let x = p.ask(&q)?;
                if x.answer.flags & FLAG_DONE != 0 {
                    return Err("FLAG_DONE at the start pose, away from the goal".into());
                }
            }
            p.sample_seq += 1;
            let q = p.sample_at(p.sample_seq, goal);
            let x = p.ask(&q)?;
            let c = x.answer;
            if c.flags & FLAG_DONE == 0 || c.cmd != Command::STOP {
                return Err(format!(
                    "at the goal ({gx:.3}, {gy:.3}): flags {}, command ({}, {})",
                    c.flags, c.cmd.v, c.cmd.omega
                ));
            }
            Ok("no flag at the start; at the goal FLAG_DONE with (0, 0)".into())
        })(),
    );
    r.check(
        "done.repeat",
        s::DONE,
        (|| {
            p.sample_seq += 1;
            let q = p.sample_at(p.sample_seq, goal);
            let c = p.ask(&q)?.answer;
            if c.flags & FLAG_DONE == 0 || c.cmd != Command::STOP {
                return Err(format!(
                    "after FLAG_DONE: flags {}, command ({}, {})",
                    c.flags, c.cmd.v, c.cmd.omega
                ));
            }
            Ok("the next sample is answered with FLAG_DONE and (0, 0) again".into())
        })(),
    );
}
