//! `ispace conformance plant --listen HOST:PORT`: the tester plays a controller; the plant
//! under test is pointed at it, and the tester checks the plant's samples and how it takes
//! (or refuses) the commands it is sent, against `docs/PROTOCOL.md`.
//!
//! Whether the plant applied a command is read from its next sample (`applied_sample_seq`
//! and the applied speeds), so a datagram it must refuse is sent just before a genuine
//! answer with other speeds: a plant that took the bad one shows it.

use super::case::{section as s, Report};
use super::expect::Role;
use super::link::{ms, Link};
use super::plant_cases as cases;
use super::plant_sequence as seq;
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
    let Some(first) = seq::first_sample(&mut c, &mut r) else {
        return r;
    };
    if !seq::sampling(&mut c, &mut r, &first, periodic) {
        return r;
    }
    // Answered after HOLD: applied, and its round trip reported.
    let applied = cases::applied_and_timed(&mut c, &mut r);
    r.check("command.applied", s::ACCEPT, applied);
    let mut goods = seq::Goods::new();
    seq::refused_answers(&mut c, &mut r, &first, periodic, &mut goods);
    seq::malformed(&mut c, &mut r, &first, &mut goods);
    seq::auth(&mut c, &mut r, &first, &mut goods);
    seq::reference(&mut c, &mut r, middleware, &mut goods);
    seq::end(&mut c, &mut r, goal);
    r
}
