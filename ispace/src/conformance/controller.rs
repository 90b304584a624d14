//! `ispace conformance controller HOST:PORT`: the tester plays a plant against the
//! controller under test and checks its answers against `docs/PROTOCOL.md`.

use super::case::{section as s, Report};
use super::controller_cases as cases;
use super::controller_reference;
use super::controller_sequence as seq;
use super::expect::Role;
use super::link::{ms, Link, Received, ANSWER_WAIT};
use common::path::Path;
use common::scenario::MiddlewareKind;
use proto::geom::{Command, Pose};
use proto::wire::{self, ControlPacket, Header, Packet, ReferencePacket, SensorPacket};
use std::time::Instant;

/// Largest forward jump of `sample_seq` a controller accepts (§12.1).
pub(super) const MAX_JUMP: u64 = 1 << 24;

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
        let header = Header {
            plant_id: self.plant_id,
            epoch: self.epoch,
            seq: self.seq,
            send_time_ns: now,
        };
        wire::samples::probe(header, sample_seq, pose, self.applied)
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
    let mut ex = Vec::new();
    let e1 = seq::session_start(&mut p, &mut r, &mut ex);
    r.check("answer.echo", s::ANSWER, seq::answer_echo(&mut p, &mut ex));
    r.check("answer.once", s::ANSWER, seq::answer_once(&mut p, &ex));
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

    seq::freshness_cases(&mut p, &mut r);
    seq::epoch_cases(&mut p, &mut r, e1);
    seq::malformed_cases(&mut p, &mut r);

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
    seq::unreachable(&p).unwrap_or(r)
}
