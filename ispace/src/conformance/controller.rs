//! `ispace conformance controller HOST:PORT`: the tester plays a plant against the
//! controller under test and checks its answers against `docs/PROTOCOL.md`.

use super::case::{section as s, Report};
use super::controller_cases as cases;
use super::controller_reference;
use super::craft;
use super::expect::Role;
use super::link::{ms, Link, Received, ANSWER_WAIT};
use common::path::Path;
use common::scenario::MiddlewareKind;
use proto::geom::{Command, Pose};
use proto::wire::vectors::example_control;
use proto::wire::{self, ControlPacket, Header, Packet, ReferencePacket, SensorPacket};
use std::time::Instant;

/// Largest forward jump of `sample_seq` a controller accepts (§12.1).
const MAX_JUMP: u64 = 1 << 24;

/// One sample sent and its answer.
pub(super) struct Exchange {
    pub sent: SensorPacket,
    pub sent_at: Instant,
    pub answer: ControlPacket,
    /// The whole answer when it was a reference packet (§19).
    pub reference: Option<ReferencePacket>,
    pub answered_at: Instant,
    /// The answer's length on the wire, as received.
    pub bytes: usize,
}

/// The tester as a plant.
pub(super) struct Plant {
    pub link: Link,
    pub plant_id: u32,
    pub epoch: u64,
    pub seq: u64,
    pub sample_seq: u64,
    pub start: Pose,
    /// Samples in a row the controller did not answer.
    unanswered: u32,
    /// The sample the last answer applied answered, and its command: reported in the
    /// next samples as a plant does (§11.1), which validates the address (§12.3).
    pub applied: (u64, Command),
    /// The length of the last datagram that came back, as received.
    pub last_len: Option<usize>,
    /// The last answer that did not echo its sample (the cases reading timestamps and
    /// reply numbers still look at it).
    pub unechoed: Option<Exchange>,
}

/// After this many unanswered samples in a row the controller is taken to have stopped,
/// and later cases fail at once.
const GIVE_UP: u32 = 3;

impl Plant {
    /// A sample of this session at `pose`, numbered `sample_seq`, with a fresh header seq.
    pub(super) fn sample_at(&mut self, sample_seq: u64, pose: Pose) -> SensorPacket {
        self.seq += 1;
        let now = self.link.now_ns();
        SensorPacket {
            header: Header {
                plant_id: self.plant_id,
                epoch: self.epoch,
                seq: self.seq,
                send_time_ns: now,
            },
            sample_seq,
            sample_time_ns: now,
            pose,
            applied_sample_seq: self.applied.0,
            applied: self.applied.1,
            wheel_speeds: [0.0, 0.0],
            rtt_sample_seq: 0,
            last_rtt_s: 0.0,
        }
    }

    /// The next sample of this session at the start pose.
    pub(super) fn next(&mut self) -> SensorPacket {
        self.sample_seq += 1;
        self.sample_at(self.sample_seq, self.start)
    }

    /// Start session `epoch` of plant `plant_id` (its first sample is numbered 1).
    pub(super) fn begin(&mut self, plant_id: u32, epoch: u64) {
        self.plant_id = plant_id;
        self.epoch = epoch;
        self.sample_seq = 0;
        self.applied = (0, Command::STOP);
    }

    /// Send `bytes` (the datagram of `p`) and wait for the answer the controller owes.
    pub(super) fn ask_bytes(
        &mut self,
        p: &SensorPacket,
        bytes: Vec<u8>,
    ) -> Result<Exchange, String> {
        self.unechoed = None;
        self.link.drain();
        let mut sent_at = self.link.send_bytes(&bytes);
        if self.unanswered >= GIVE_UP {
            return Err(format!(
                "the controller stopped answering ({GIVE_UP} samples unanswered)"
            ));
        }
        let mut answer = self.link.recv(ANSWER_WAIT);
        // Keyed: a cookie reply (§20) asks for the sample again, with the cookie.
        if let Some(again) = answer
            .as_ref()
            .and_then(|r| self.link.take_cookie(&r.bytes, &bytes))
        {
            sent_at = self.link.send_bytes(&again);
            answer = self.link.recv(ANSWER_WAIT);
        }
        let Some(Received { bytes: got, at }) = answer else {
            self.unanswered += 1;
            return Err(format!(
                "no answer to sample {} within {}",
                p.sample_seq,
                ms(ANSWER_WAIT)
            ));
        };
        self.unanswered = 0;
        self.last_len = Some(got.len());
        self.link.saw_round_trip(at - sent_at);
        // A reference packet (a controller running `stream`) answers like a control packet.
        let (answer, reference) = match self.link.open(&got) {
            Ok(Packet::Control(c)) => (c, None),
            Ok(Packet::Reference(r)) => (r.answer, Some(r)),
            Ok(Packet::Sensor(_)) => return Err("answered with a sensor packet".into()),
            Err(e) => {
                return Err(format!(
                    "answered with {} bytes that do not decode ({})",
                    got.len(),
                    e.reason()
                ))
            }
        };
        let x = Exchange {
            sent: *p,
            sent_at,
            answer,
            reference,
            answered_at: at,
            bytes: got.len(),
        };
        if let Err(e) = echoes(p, &answer) {
            self.unechoed = Some(x);
            return Err(e);
        }
        if answer.echo_sample_seq > self.applied.0 {
            self.applied = (answer.echo_sample_seq, answer.cmd);
        }
        Ok(x)
    }

    pub(super) fn ask(&mut self, p: &SensorPacket) -> Result<Exchange, String> {
        let bytes = self.link.wire(&Packet::Sensor(*p));
        self.ask_bytes(p, bytes)
    }

    /// Send `bytes`, which the controller must drop: no answer within the silence window ([`Link::silence`]), and then
    /// the session still answers `live` (a sample that would be stale or a replay had the
    /// dropped datagram been taken).
    pub(super) fn dropped(&mut self, bytes: &[u8], live: &SensorPacket) -> Result<String, String> {
        self.link.drain();
        self.link.send_bytes(bytes);
        let window = self.link.silence();
        if let Some(r) = self.link.recv(window) {
            return Err(format!("answered it: {}", self.describe(&r.bytes)));
        }
        self.ask(live)
            .map_err(|e| format!("dropped it, but then {e}"))?;
        Ok(format!(
            "no answer in {}, then sample {} answered",
            ms(window),
            live.sample_seq
        ))
    }

    pub(super) fn describe(&self, b: &[u8]) -> String {
        match self.link.open(b) {
            Ok(Packet::Control(c)) => format!("a control packet echoing {}", c.echo_sample_seq),
            Ok(Packet::Reference(r)) => {
                format!("a reference packet echoing {}", r.answer.echo_sample_seq)
            }
            Ok(Packet::Sensor(_)) => "a sensor packet".into(),
            Err(e) => format!("{} bytes that do not decode ({})", b.len(), e.reason()),
        }
    }
}

/// The answer echoes `p`: same plant and session, its sample number and time.
fn echoes(p: &SensorPacket, c: &ControlPacket) -> Result<(), String> {
    let (want, got) = (
        (
            p.header.plant_id,
            p.header.epoch,
            p.sample_seq,
            p.sample_time_ns,
        ),
        (
            c.header.plant_id,
            c.header.epoch,
            c.echo_sample_seq,
            c.echo_sample_time_ns,
        ),
    );
    if want != got {
        return Err(format!(
            "answer does not echo the sample: (plant, epoch, sample, time) {got:?}, expected {want:?}"
        ));
    }
    Ok(())
}

/// Samples sent back to back, as a periodic plant's arrive when the network bunches them
/// (§11.5): each answered once, in order, whatever the loop.
fn every(p: &mut Plant) -> Result<String, String> {
    const N: usize = 6;
    let qs: Vec<SensorPacket> = (0..N).map(|_| p.next()).collect();
    p.link.drain();
    for q in &qs {
        let b = p.link.wire(&Packet::Sensor(*q));
        p.link.send_bytes(&b);
    }
    let mut got = Vec::new();
    while let Some(x) = p.link.recv(if got.len() < N {
        ANSWER_WAIT
    } else {
        p.link.silence()
    }) {
        let answer = match p.link.open(&x.bytes) {
            Ok(Packet::Control(c)) => c,
            Ok(Packet::Reference(r)) => r.answer,
            _ => continue,
        };
        got.push(answer.echo_sample_seq);
        // Reported applied in the next samples, as a plant does (§11.1).
        if answer.echo_sample_seq > p.applied.0 {
            p.applied = (answer.echo_sample_seq, answer.cmd);
        }
    }
    let want: Vec<u64> = qs.iter().map(|q| q.sample_seq).collect();
    if got == want {
        Ok(format!(
            "{N} samples sent back to back, each answered once, in order"
        ))
    } else {
        Err(format!(
            "samples {want:?} sent back to back were answered as {got:?}: not each once, in order"
        ))
    }
}

/// Wall-clock nanoseconds: epochs above any earlier run's.
pub(super) fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_nanos() as u64)
}

/// Run every case against the controller behind `link`, on `path` with `goal_radius`;
/// the reference cases (§19) apply when the scenario's middleware is `stream`.
pub fn run(link: Link, path: &Path, goal_radius: f64, middleware: MiddlewareKind) -> Report {
    let mut r = Report::new(Role::Controller);
    let mut p = Plant {
        link,
        plant_id: 1,
        epoch: 0,
        seq: 0,
        sample_seq: 0,
        start: path.start_pose(),
        unanswered: 0,
        applied: (0, Command::STOP),
        last_len: None,
        unechoed: None,
    };
    r.check("vectors", s::VECTORS, cases::vectors(&mut p));

    // A session, and the answers of its first samples.
    let e1 = wall_ns();
    p.begin(1, e1);
    let first = p.next();
    let mut ex = Vec::new();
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
    r.check("answer.echo", s::ANSWER, {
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
    });
    r.check("answer.once", s::ANSWER, {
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
    });
    r.check("answer.every", s::ANSWER, every(&mut p));
    if middleware.tracks_plans() {
        r.check(
            "reference.plan",
            s::REFERENCE,
            controller_reference::plans(&ex),
        );
    } else {
        r.not_applicable(
            "reference.plan",
            s::REFERENCE,
            &format!("the scenario's middleware, {middleware}, sends no plans"),
        );
    }
    r.check("reply.seq", s::REPLY_SEQ, cases::reply_seqs(&ex));
    r.check("timestamps", s::TIMESTAMPS, cases::timestamps(&p.link, &ex));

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

    // Epochs.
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

    if p.link.keyed() {
        // A keyed controller answers a new session's first contact with a cookie reply
        // (§20), shorter than the sample: its address is validated before any answer.
        r.not_applicable(
            "amplification.budget",
            s::AMPLIFICATION,
            "keyed: first contact is answered with a cookie reply (§20)",
        );
    } else {
        r.check(
            "amplification.budget",
            s::AMPLIFICATION,
            super::controller_amplification::budget(&mut p),
        );
    }
    cases::auth_cases(&mut p, &mut r);
    super::controller_cookie::cookie_cases(&mut p, &mut r);
    cases::done_cases(&mut p, path, goal_radius, &mut r);
    if p.link.heard == 0 {
        // Every case failed for one reason: say it once.
        let at = p.link.peer().map_or("?".into(), |a| a.to_string());
        let strangers = match p.link.strangers {
            0 => String::new(),
            n => format!(" ({n} datagrams came from other addresses)"),
        };
        return Report::unreachable(
            Role::Controller,
            format!(
                "nothing answers at {at}: no datagram came back to {} samples{strangers}; is \
                 the controller running and listening there, with the same --key-file?",
                p.seq
            ),
        );
    }
    r
}
