//! `ispace conformance plant --listen HOST:PORT`: the tester plays a controller; the plant
//! under test is pointed at it, and the tester checks the plant's samples and how it takes
//! (or refuses) the commands it is sent, against `docs/PROTOCOL.md`.
//!
//! Whether the plant applied a command is read from its next sample (`applied_sample_seq`
//! and the applied speeds), so a datagram it must refuse is sent just before a genuine
//! answer with other speeds: a plant that took the bad one shows it.

use super::case::{section as s, Report};
use super::craft;
use super::expect::Role;
use super::link::{ms, Link};
use super::plant_cases as cases;
use super::plant_reference;
use common::path::Path;
use common::scenario::MiddlewareKind;
use proto::geom::Command;
use proto::wire::{ControlPacket, Header, Packet, SensorPacket};
use std::time::{Duration, Instant};

/// Longest wait for the plant's first sample.
pub const FIRST_WAIT: Duration = Duration::from_secs(30);
/// Longest wait for a sample the plant owes: a resend timeout (1 s by default, §11.2)
/// and more.
pub(super) const SAMPLE_WAIT: Duration = Duration::from_secs(3);
/// Shortest resend timeout allowed (§11.2), less 5 ms of arrival jitter.
pub(super) const MIN_RESEND: Duration = Duration::from_millis(45);
/// How long the tester holds its answer in the timestamp case.
pub(super) const HOLD: Duration = Duration::from_millis(20);
/// After `FLAG_DONE`, how long the plant must stay silent.
pub(super) const DONE_SILENCE: Duration = Duration::from_millis(1500);
/// Samples read while waiting for an answer to show as applied.
const CROSSING: usize = 3;
/// The same in the periodic loop, where a sample leaves every tick.
pub(super) const PERIODIC_CROSSING: usize = 10;
/// Periodic: the samples after a datagram the plant must refuse that must not show it.
const PERIODIC_WATCH: usize = 3;
/// The speeds of every datagram the plant must refuse.
pub(super) const BAD: Command = Command {
    v: 0.0,
    omega: -0.77,
};

#[derive(Debug, Clone, Copy)]
pub(super) struct Sample {
    pub p: SensorPacket,
    pub at: Instant,
}

/// The tester as a controller.
pub(super) struct Controller {
    pub link: Link,
    pub seq: u64,
    /// Every sample received, in order.
    pub log: Vec<Sample>,
    /// The plant stopped sending.
    gone: bool,
    /// The periodic loop's sampling period (§11.5), when the plant runs it.
    pub periodic: Option<f64>,
}

impl Controller {
    /// The next datagram, which must be a sensor packet, within `wait`. Once the plant has
    /// let one wait pass, it has stopped: later cases fail at once.
    pub(super) fn sample(&mut self, wait: Duration) -> Result<Sample, String> {
        if self.gone {
            return Err("the plant sends no more samples".into());
        }
        let Some(r) = self.link.recv(wait) else {
            self.gone = true;
            return Err(format!("no sample within {}", ms(wait)));
        };
        match self.link.open(&r.bytes) {
            Ok(Packet::Sensor(p)) => {
                let s = Sample { p, at: r.at };
                self.log.push(s);
                Ok(s)
            }
            Ok(Packet::Control(_) | Packet::Reference(_)) => Err("sent a control packet".into()),
            Err(e) => Err(format!(
                "sent {} bytes that do not decode ({})",
                r.bytes.len(),
                e.reason()
            )),
        }
    }

    /// The answer to `to` with `cmd` and `flags` (next header seq, times now).
    pub(super) fn answer(&mut self, to: &Sample, cmd: Command, flags: u8) -> ControlPacket {
        self.seq += 1;
        let now = self.link.now_ns();
        ControlPacket {
            header: Header {
                plant_id: to.p.header.plant_id,
                epoch: to.p.header.epoch,
                seq: self.seq,
                send_time_ns: now,
            },
            echo_sample_seq: to.p.sample_seq,
            echo_sample_time_ns: to.p.sample_time_ns,
            cmd,
            ctrl_recv_ns: self.link.ns(to.at).min(now),
            ctrl_send_ns: now,
            flags,
        }
    }

    pub(super) fn send(&self, c: &ControlPacket) -> Vec<u8> {
        let b = self.link.wire(&Packet::Control(*c));
        self.link.send_bytes(&b);
        b
    }

    /// The first of the next [`CROSSING`] samples that applies the answer to `to` with
    /// speeds `cmd` (earlier ones are resends that crossed the answer, when the tester was
    /// slow to send it); an error if none does, or one applies [`BAD`].
    pub(super) fn until_applied(&mut self, to: &Sample, cmd: Command) -> Result<Sample, String> {
        // Periodic: the samples of the ticks before the answer landed come first.
        let crossing = if self.periodic.is_some() {
            PERIODIC_CROSSING
        } else {
            CROSSING
        };
        for _ in 0..crossing {
            let k = self.sample(SAMPLE_WAIT)?;
            if same(k.p.applied, BAD) {
                return Err(format!(
                    "sample {} applies a refused command",
                    k.p.sample_seq
                ));
            }
            if k.p.applied_sample_seq == to.p.sample_seq && same(k.p.applied, cmd) {
                return Ok(k);
            }
        }
        Err(format!(
            "none of {crossing} samples applies the genuine answer to {}",
            to.p.sample_seq
        ))
    }

    /// Send `bad`, which the plant must refuse: the sample outstanding stays unanswered,
    /// so the plant's next sample (a resend, after its timeout) still applies what the
    /// last one did, and not [`BAD`]. Then the genuine answer to that sample, with speeds
    /// `good`, must still be taken.
    pub(super) fn refused(&mut self, bad: &[u8], good: Command) -> Result<String, String> {
        if self.periodic.is_some() {
            return self.refused_periodic(bad, good);
        }
        let m = *self.log.last().ok_or("no sample")?;
        self.link.send_bytes(bad);
        let n = self.sample(SAMPLE_WAIT)?;
        let (seq, cmd) = (n.p.applied_sample_seq, n.p.applied);
        let took = if spacing(&m, &n) < MIN_RESEND {
            Some(format!(
                "sample {} came {} after the outstanding {}: something released it",
                n.p.sample_seq,
                ms(spacing(&m, &n)),
                m.p.sample_seq
            ))
        } else if seq != m.p.applied_sample_seq || same(cmd, BAD) {
            Some(format!(
                "took it: sample {} applies the answer to {seq} ({}, {})",
                n.p.sample_seq, cmd.v, cmd.omega
            ))
        } else {
            None
        };
        if let Some(e) = took {
            // The genuine answer all the same, so that the next case starts from a command
            // the plant was meant to take, not from the one it should have refused.
            let g = self.answer(&n, good, 0);
            self.send(&g);
            let _ = self.until_applied(&n, good);
            return Err(e);
        }
        let g = self.answer(&n, good, 0);
        self.send(&g);
        self.until_applied(&n, good)
            .map_err(|e| format!("refused it, but then {e}"))?;
        Ok(format!(
            "refused: sample {} stayed outstanding, resent as {} after {}; the genuine answer to {} then applied",
            m.p.sample_seq,
            n.p.sample_seq,
            ms(spacing(&m, &n)),
            n.p.sample_seq
        ))
    }
}

impl Controller {
    /// [`Controller::refused`] in the periodic loop (§11.5): samples keep coming every
    /// tick, and none of the next [`PERIODIC_WATCH`] may report `bad` applied (the command
    /// held stays the one before it, and never [`BAD`]); then the genuine answer to the
    /// newest sample, with speeds `good`, must be taken.
    fn refused_periodic(&mut self, bad: &[u8], good: Command) -> Result<String, String> {
        let m = *self.log.last().ok_or("no sample")?;
        self.link.send_bytes(bad);
        let mut n = m;
        for _ in 0..PERIODIC_WATCH {
            n = self.sample(SAMPLE_WAIT)?;
            let (seq, cmd) = (n.p.applied_sample_seq, n.p.applied);
            if seq != m.p.applied_sample_seq || same(cmd, BAD) {
                let g = self.answer(&n, good, 0);
                self.send(&g);
                let _ = self.until_applied(&n, good);
                return Err(format!(
                    "took it: sample {} applies the answer to {seq} ({}, {})",
                    n.p.sample_seq, cmd.v, cmd.omega
                ));
            }
        }
        let g = self.answer(&n, good, 0);
        self.send(&g);
        self.until_applied(&n, good)
            .map_err(|e| format!("refused it, but then {e}"))?;
        Ok(format!(
            "refused: samples {}..{} still apply the answer to {}; the genuine answer to {} then applied",
            m.p.sample_seq + 1,
            n.p.sample_seq,
            m.p.applied_sample_seq,
            n.p.sample_seq
        ))
    }
}

/// How long after sample `a` sample `b` came: the longer of the gap between their arrivals
/// and the gap between their sampling instants on the plant's clock (so neither the
/// network's jitter nor a robot that dates samples by an older reading makes a resend look
/// early).
pub(super) fn spacing(a: &Sample, b: &Sample) -> Duration {
    let taken = b.p.sample_time_ns.saturating_sub(a.p.sample_time_ns);
    b.at.saturating_duration_since(a.at)
        .max(Duration::from_nanos(taken))
}

pub(super) fn same(a: Command, b: Command) -> bool {
    (a.v - b.v).abs() < 1e-12 && (a.omega - b.omega).abs() < 1e-12
}

/// Run every case against the plant that sends to `link`; the reference cases (§19)
/// apply when the scenario's middleware is `stream`. With `goal` (the path and the goal
/// radius), the run ends by driving the robot through the goal (§14, the plant's own goal
/// check) instead of with `FLAG_DONE`.
pub fn run(
    link: Link,
    middleware: MiddlewareKind,
    periodic: Option<f64>,
    goal: Option<(&Path, f64)>,
) -> Report {
    let mut r = Report::new(Role::Plant);
    let mut c = Controller {
        link,
        seq: 0,
        log: Vec::new(),
        gone: false,
        periodic,
    };
    let first = match c.sample(FIRST_WAIT) {
        Ok(f) => f,
        Err(e) if c.link.heard == 0 => {
            let at = c.link.local_addr();
            return Report::unreachable(
                Role::Plant,
                format!(
                    "nothing arrived at {at} ({e}): is the plant under test running, with \
                     --controller {at}?"
                ),
            );
        }
        Err(e) => {
            r.check("session.start", s::SESSIONS, Err(e));
            return r;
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

    if let Some(period) = periodic {
        r.not_applicable("stop_and_wait", s::SAMPLING, "the periodic loop (§11.5)");
        r.not_applicable(
            "resend",
            s::RESEND,
            "the periodic loop sends no resends (§11.5)",
        );
        let sampled = cases::periodic_sampling(&mut c, &first, period);
        r.check("periodic.sampling", s::LOOP_PERIODIC, sampled);
    } else {
        // Unanswered: the plant waits for its resend timeout, then sends a fresh sample.
        let resent = c.sample(SAMPLE_WAIT);
        let gap = resent.as_ref().map(|n| spacing(&first, n));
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
            return r;
        }
        r.not_applicable(
            "periodic.sampling",
            s::LOOP_PERIODIC,
            "the stop-and-wait loop",
        );
    }

    // Answered after HOLD: applied, and its round trip reported.
    let applied = cases::applied_and_timed(&mut c, &mut r);
    r.check("command.applied", s::ACCEPT, applied);

    let mut goods = (1..).map(|i| Command::new(0.0, 0.01 * i as f64));
    let mut next_good = || goods.next().unwrap_or(Command::STOP);

    let bad_to = |c: &mut Controller, f: &dyn Fn(&mut ControlPacket)| {
        let m = *c.log.last().unwrap_or(&first);
        let mut x = c.answer(&m, BAD, 0);
        f(&mut x);
        (m, x)
    };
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
            c.refused(&b, next_good()).map(|d| {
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
            Some(_) => cases::duplicate_periodic(&mut c, next_good(), next_good()),
            None => cases::duplicate(&mut c, next_good()),
        },
    );
    {
        let (_, x) = bad_to(&mut c, &|x| x.echo_sample_time_ns += 1);
        let b = c.link.wire(&Packet::Control(x));
        r.check("echo.mismatch", s::ACCEPT, c.refused(&b, next_good()));
    }
    {
        let (_, x) = bad_to(&mut c, &|x| x.echo_sample_seq += 5);
        let b = c.link.wire(&Packet::Control(x));
        r.check("echo.unknown_sample", s::ACCEPT, c.refused(&b, next_good()));
    }
    {
        let (_, x) = bad_to(&mut c, &|x| x.header.epoch = x.header.epoch.wrapping_add(1));
        let b = c.link.wire(&Packet::Control(x));
        r.check("epoch.wrong", s::SESSIONS, c.refused(&b, next_good()));
    }
    {
        let (_, x) = bad_to(&mut c, &|x| {
            x.header.plant_id = x.header.plant_id.wrapping_add(1)
        });
        let b = c.link.wire(&Packet::Control(x));
        r.check("plant_id.wrong", s::SESSIONS, c.refused(&b, next_good()));
    }
    for id in craft::CLASSES {
        let (m, x) = bad_to(&mut c, &|_| {});
        let section = if id == "malformed.bad_version" || id == "malformed.unknown_kind" {
            s::VERSIONS
        } else {
            s::CHECKS
        };
        match craft::malformed(id, &Packet::Control(x), &Packet::Sensor(m.p), c.link.key()) {
            Some(b) => {
                let good = next_good();
                r.check(id, section, c.refused(&b, good));
            }
            None => r.not_applicable(id, section, "no such datagram"),
        }
    }
    if let Some(key) = c.link.key().cloned() {
        let (_, x) = bad_to(&mut c, &|_| {});
        let b = craft::unsealed(&Packet::Control(x));
        r.check("auth.unauthenticated", s::AUTH, c.refused(&b, next_good()));
        let (_, x) = bad_to(&mut c, &|_| {});
        let flipped = craft::flipped_tag(&Packet::Control(x), &key);
        let foreign = craft::foreign_tag(&Packet::Control(x));
        c.link.send_bytes(&flipped);
        r.check(
            "auth.bad_tag",
            s::AUTH,
            c.refused(&foreign, next_good())
                .map(|d| format!("a flipped tag bit and another key's tag: {d}")),
        );
        let used = c.seq;
        let (_, x) = bad_to(&mut c, &|x| x.header.seq = used);
        let b = c.link.wire(&Packet::Control(x));
        r.check(
            "auth.replay",
            s::REPLAY,
            c.refused(&b, next_good())
                .map(|d| format!("header seq {used} reused: {d}")),
        );
        r.not_applicable("auth.sealed_without_key", s::AUTH, "the plant has a key");
    } else {
        for id in ["auth.unauthenticated", "auth.bad_tag"] {
            r.not_applicable(id, s::AUTH, "no --key-file");
        }
        r.not_applicable("auth.replay", s::REPLAY, "no --key-file");
        let (_, x) = bad_to(&mut c, &|_| {});
        let b = craft::sealed_with_example_key(&Packet::Control(x));
        r.check(
            "auth.sealed_without_key",
            s::AUTH,
            c.refused(&b, next_good()),
        );
    }
    if middleware.tracks_plans() {
        r.check(
            "reference.applied",
            s::REFERENCE,
            plant_reference::applied(&mut c),
        );
    } else {
        let why = format!("the scenario's middleware, {middleware}, sends no plans");
        r.not_applicable("reference.applied", s::REFERENCE, &why);
    }
    // Every plant drops a malformed kind 3, whether it tracks plans or not (§19.2).
    let refused = plant_reference::malformed(&mut c).and_then(|bad| {
        let mut seen = Vec::new();
        for (what, b) in bad {
            let d = c
                .refused(&b, next_good())
                .map_err(|e| format!("{what}: {e}"))?;
            seen.push(format!("{what}: {d}"));
        }
        Ok(seen.join("; "))
    });
    r.check("reference.malformed", s::REFERENCE, refused);
    r.check("header.seq", s::HEADER, cases::numbering(&c.log));
    r.check("watchdog", s::WATCHDOG, cases::watchdog(&mut c));
    match goal {
        // The run ends at the goal, so FLAG_DONE cannot be tried after it.
        Some((path, radius)) => {
            r.not_applicable("done.stop", s::DONE, "--to-goal: the run ends at the goal");
            r.check(
                "goal",
                s::DONE,
                super::plant_goal::goal(&mut c, path, radius),
            );
        }
        None => {
            r.check("done.stop", s::DONE, cases::done(&mut c));
            r.not_applicable(
                "goal",
                s::DONE,
                "without --to-goal: the run ends with FLAG_DONE",
            );
        }
    }
    r
}
