//! Faults for the conformance tester's mutation matrix (docs/PROTOCOL.md §18): with
//! `controller --fault NAME` this controller differs from a correct one by exactly one
//! documented flaw, applied to each datagram as it arrives ([`Fault::incoming`]) or each
//! reply as it leaves ([`Fault::apply`]). Hidden from `--help`: it exists so that a test
//! can show each conformance case catching its own flaw.

mod checks;

use checks::Check;
use proto::auth::{self, Key, TAG_LEN};
use proto::geom::Pose;
use proto::wire::{
    self, ControlPacket, DecodeError, Packet, Plan, ReferencePacket, ReferencePoint, SensorPacket,
    FLAG_DONE, MAX_REFERENCE_POINTS,
};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Fault {
    /// Every reply's header `seq` is 1 (§12.2: it must rise).
    ReplySeqRepeats,
    /// `ctrl_send_ns` (and the header's `send_time_ns`) written as `ctrl_recv_ns`: t3 = t2
    /// (§13).
    ZeroProcessingTime,
    /// Every reply sent twice (§12.1: exactly one answer per sample).
    AnswersTwice,
    /// `FLAG_DONE` never set (§14).
    NoDone,
    /// `FLAG_DONE` set on every reply (§14: only at the goal).
    DoneEverywhere,
    /// Every reply, validated address or not, a reference packet of the most points: ten
    /// times a sample's bytes (§12.3).
    Amplifies,
    /// One session per address: every sample is taken as the first plant id's (§10.2:
    /// a session is an address and a plant id); replies carry the sample's own id.
    IgnoresPlantId,
    /// No `sample_seq` check: every sample is renumbered above the last as it arrives, so
    /// older, repeated and far-ahead samples are answered (§12.1); replies echo the
    /// sample's own number.
    NoStaleCheck,
    /// A wrong tag ignored: a sealed datagram whose tag fails is sealed again with the key
    /// and taken (§9.2).
    AcceptsBadTag,
    /// No replay window: every sealed sample's header `seq` is renumbered above the last
    /// as it arrives (§9.3).
    NoReplayWindow,
    /// The stop-and-wait loop assumed (§11.5): a sample arriving within 1 ms of the
    /// session's last reply that reports an older answer applied (not none) is not
    /// answered, so of samples sent back to back only the first is.
    WaitsForApplied,
    /// A gap refused: a sample more than one above the session's last is not answered
    /// (§11.2: after lost answers the next sample is a fresh one, numbered on).
    RefusesGaps,
    /// The first answer of a session (to sample 1) padded with one zero byte (§6: a
    /// control packet is 83 bytes).
    PadsFirstAnswer,
    /// The header's `send_time_ns` echoed as `echo_sample_time_ns` (§12.1: the sample's
    /// own `sample_time_ns` is echoed).
    EchoesSendTime,
    /// A datagram that repeats the last one byte for byte is answered again (§12.1: a
    /// sample already answered is dropped).
    AnswersDuplicates,
    /// No bound on a forward jump: a sample more than 2^24 above the session's last is
    /// answered (§12.1).
    AcceptsFarJumps,
    /// The first answer in a plant's new epoch carries the epoch before it (the session's
    /// epoch updated after the answer is built; §10.2: a new epoch is a new session).
    StaleEpochFirst,
    /// With a key, a sample of an older epoch taken into the newest one (§10.2: keyed, an
    /// older epoch is dropped).
    TakesOldEpoch,
    /// The §8.1 `too_short` check skipped: the datagram is read as the session's next
    /// sample (the last sample taken, numbered one on).
    TakesTooShort,
    /// The `too_long` check skipped, likewise.
    TakesTooLong,
    /// The magic not checked, likewise.
    TakesBadMagic,
    /// A future version (3 and above) read as this one, likewise (§7).
    TakesBadVersion,
    /// An unknown kind read as a sample, likewise (§7).
    TakesUnknownKind,
    /// The length of the kind not checked, likewise.
    TakesBadLength,
    /// Non-finite values not checked, likewise (§8.3).
    TakesNonFinite,
    /// The plausibility bounds not checked, likewise (§8.3).
    TakesOutOfRange,
    /// A packet of the wrong kind (a control or reference packet) read as a sample,
    /// likewise.
    TakesWrongKind,
    /// With a key, a plain (version 1) packet taken as if sealed (§9).
    TakesUnauthenticated,
    /// Without a key, a sealed (version 2) packet read with its tag stripped (§9: a
    /// receiver without a key drops version 2).
    TakesSealedWithoutKey,
    /// With a key, a sample the session already took, sent again from a second address,
    /// answered there (with a cookie reply: §20 drops it whatever its address).
    AnswersReplayElsewhere,
    /// With a key, a known session's sample from a new address answered at once, without
    /// a cookie (§20: the new address is validated first).
    MigratesWithoutCookie,
    /// `FLAG_DONE` on the first answer at the goal only (§14: every answer at the goal
    /// carries it).
    DoneOnce,
    /// A sample reporting the round trip of a sample this session never answered
    /// (`rtt_sample_seq`) dropped (§12.1: a fresh sample is answered, whatever it reports).
    ChecksReportedRtt,
    /// A plan cut to its first point, which ends at the sample's instant (§19.4: a plan
    /// lasts at least the round trip).
    ShortPlans,
}

/// The plant id a shadow session answers under: a datagram the correct controller drops
/// is handed on under it, so the core answers it without touching the real session, and
/// the answer leaves under the sample's own id.
const SHADOW: u32 = 1 << 31;

/// What the stateful faults remember (one controller, one tester, one thread).
struct State {
    first_plant_id: Option<u32>,
    /// ((epoch, sample seq), the sample's own plant id) of the samples taken last.
    plant_ids: VecDeque<((u64, u64), u32)>,
    renumbered: u64,
    /// (number given, sample's own number), of the samples whose replies are due.
    sample_seqs: VecDeque<(u64, u64)>,
    /// (plant id, epoch) -> the sample seq the last reply answered, and when.
    answered: Vec<((u32, u64), u64, Instant)>,
    /// (plant id, epoch) -> the last sample seq let through.
    seen: Vec<((u32, u64), u64)>,
    /// The last datagram that came, and the last sample that decoded.
    last_bytes: Vec<u8>,
    last_sample: Option<SensorPacket>,
    /// Sample seq -> the header's send time of that sample ([`Fault::EchoesSendTime`]).
    send_times: VecDeque<(u64, u64)>,
    /// plant id -> (the newest epoch, the last sample seq taken in it, the address).
    sessions: Vec<(u32, u64, u64, Option<SocketAddr>)>,
    /// (plant id, epoch, echoed sample seq) of the answers sent.
    answers: VecDeque<(u32, u64, u64)>,
    /// (plant id, epoch) of the sessions sent `FLAG_DONE`.
    done: Vec<(u32, u64)>,
    /// (plant id, new epoch, its first sample seq) -> the epoch before it.
    renewed: VecDeque<((u32, u64, u64), u64)>,
    /// A known session's sample from a new address (being handled now), and the last answer.
    migrating: Option<SensorPacket>,
    last_answer: Option<ControlPacket>,
}

static STATE: Mutex<State> = Mutex::new(State {
    first_plant_id: None,
    plant_ids: VecDeque::new(),
    renumbered: 0,
    sample_seqs: VecDeque::new(),
    answered: Vec::new(),
    seen: Vec::new(),
    last_bytes: Vec::new(),
    last_sample: None,
    send_times: VecDeque::new(),
    sessions: Vec::new(),
    answers: VecDeque::new(),
    done: Vec::new(),
    renewed: VecDeque::new(),
    migrating: None,
    last_answer: None,
});

/// Replies remembered for the stateful faults.
const DUE: usize = 4096;

fn sealed(key: Option<&Key>, p: &Packet, cookie: Option<&proto::cookie::Cookie>) -> Vec<u8> {
    let mut b = Vec::with_capacity(wire::MAX_DATAGRAM);
    wire::encode(p, &mut b);
    if let Some(k) = key {
        auth::seal_with_cookie(k, cookie, &mut b);
    }
    b
}

fn push<T>(q: &mut VecDeque<T>, v: T) {
    if q.len() == DUE {
        q.pop_front();
    }
    q.push_back(v);
}

impl Fault {
    /// The receive check this fault skips, if it is one of those.
    fn skips(self) -> Option<Check> {
        Some(match self {
            Fault::TakesTooShort => Check::Class("too_short"),
            Fault::TakesTooLong => Check::Class("too_long"),
            Fault::TakesBadMagic => Check::Class("bad_magic"),
            Fault::TakesBadVersion => Check::Class("bad_version"),
            Fault::TakesUnknownKind => Check::Class("unknown_kind"),
            Fault::TakesBadLength => Check::Class("bad_length"),
            Fault::TakesNonFinite => Check::Class("non_finite"),
            Fault::TakesOutOfRange => Check::Class("out_of_range"),
            Fault::TakesWrongKind => Check::Class("wrong_kind"),
            Fault::TakesUnauthenticated => Check::Unauthenticated,
            Fault::TakesSealedWithoutKey => Check::SealedWithoutKey,
            _ => return None,
        })
    }

    /// The datagram `bytes` from `from` as the faulty controller reads it (`None`: as it
    /// came).
    pub fn incoming(self, key: Option<&Key>, from: SocketAddr, bytes: &[u8]) -> Option<Vec<u8>> {
        let mut st = lock();
        let got = auth::decode_with_cookie(key, bytes);
        let repeat = st.last_bytes == bytes;
        st.last_bytes = bytes.to_vec();
        st.migrating = None;
        if let Some(check) = self.skips() {
            let plain = got.as_ref().map(|(p, _)| *p).map_err(|e| *e);
            if check.fails(key, bytes, &plain) {
                return check.taken(key, bytes, st.last_sample.as_ref());
            }
        }
        if let Ok((Packet::Sensor(s), _)) = &got {
            st.last_sample = Some(*s);
        }
        if self == Fault::AcceptsBadTag {
            return resealed(key?, bytes);
        }
        let (Packet::Sensor(mut s), cookie) = got.ok()? else {
            return None;
        };
        let before = st.track_session(&s, from);
        if let Verdict::Read(read) = self.sample(&mut st, key, from, &mut s, before, repeat) {
            return read;
        }
        let cookie = if s.header.plant_id & SHADOW != 0 {
            None
        } else {
            cookie
        };
        Some(sealed(key, &Packet::Sensor(s), cookie.as_ref()))
    }

    /// What this fault does with the sample `s` (from `from`; `before`: its session before
    /// it; `repeat`: the datagram repeats the last byte for byte).
    fn sample(
        self,
        st: &mut State,
        key: Option<&Key>,
        from: SocketAddr,
        s: &mut SensorPacket,
        before: Before,
        repeat: bool,
    ) -> Verdict {
        let Before {
            known,
            epoch,
            last,
            addr,
        } = before;
        let id = s.header.plant_id;
        match self {
            Fault::EchoesSendTime => {
                push(&mut st.send_times, (s.sample_seq, s.header.send_time_ns));
                return Verdict::Read(None);
            }
            Fault::AnswersDuplicates if repeat => s.header.plant_id |= SHADOW,
            Fault::AcceptsFarJumps
                if s.header.epoch == epoch && s.sample_seq > last + (1 << 24) && last > 0 =>
            {
                s.header.plant_id |= SHADOW
            }
            Fault::StaleEpochFirst if known && s.header.epoch > epoch => {
                let k = (id, s.header.epoch, s.sample_seq);
                push(&mut st.renewed, (k, epoch));
                return Verdict::Read(None);
            }
            Fault::TakesOldEpoch if key.is_some() && s.header.epoch < epoch => {
                s.header.epoch = epoch;
            }
            Fault::AnswersReplayElsewhere
                if addr.is_some_and(|a| a != from)
                    && st.answers.contains(&(id, s.header.epoch, s.sample_seq)) =>
            {
                s.header.plant_id |= SHADOW
            }
            Fault::MigratesWithoutCookie if addr.is_some_and(|a| a != from) => {
                // Whatever cookie it carries (another address's): the reply it gets now.
                st.migrating = Some(*s);
                return Verdict::Read(None);
            }
            Fault::ChecksReportedRtt if s.rtt_sample_seq != 0 => {
                let asked = (id, s.header.epoch, s.rtt_sample_seq);
                let dropped = !st.answers.contains(&asked);
                return Verdict::Read(dropped.then(Vec::new));
            }
            Fault::IgnoresPlantId => {
                let first = *st.first_plant_id.get_or_insert(s.header.plant_id);
                push(
                    &mut st.plant_ids,
                    ((s.header.epoch, s.sample_seq), s.header.plant_id),
                );
                s.header.plant_id = first;
            }
            Fault::NoStaleCheck => {
                st.renumbered += 1;
                let n = st.renumbered;
                push(&mut st.sample_seqs, (n, s.sample_seq));
                s.sample_seq = n;
            }
            Fault::NoReplayWindow => {
                if key.is_none() {
                    return Verdict::Read(None);
                }
                st.renumbered += 1;
                s.header.seq = st.renumbered;
            }
            Fault::RefusesGaps => return Verdict::Read(st.refuse_gap(s)),
            Fault::WaitsForApplied => return Verdict::Read(st.wait_for_applied(s)),
            _ => return Verdict::Read(None),
        }
        Verdict::Rewritten
    }

    /// Change the reply `pkt` (stamped, and sealed with `key` if there is one) in place;
    /// a second datagram to send after it, if the fault sends one.
    pub fn apply(self, key: Option<&Key>, pkt: &mut Vec<u8>) -> Option<Vec<u8>> {
        if self == Fault::AnswersTwice {
            return Some(pkt.clone());
        }

        if self == Fault::MigratesWithoutCookie && proto::cookie::is_reply(pkt) {
            migrated_answer(key, pkt);
            return None;
        }
        let mut p = auth::decode(key, pkt).ok()?;
        if let (Fault::ShortPlans, Packet::Reference(r)) = (self, &mut p) {
            cut_plan(r);
        }
        let answer: &mut ControlPacket = match &mut p {
            Packet::Control(c) => c,
            Packet::Reference(r) => &mut r.answer,
            Packet::Sensor(_) => return None,
        };
        answer.header.plant_id &= !SHADOW;
        remember_answer(answer);
        let pad = self.change_answer(answer);
        if self == Fault::Amplifies {
            p = amplified(*answer);
        }
        pkt.clear();
        wire::encode(&p, pkt);
        if let Some(k) = key {
            auth::seal(k, pkt);
        }
        if pad {
            pkt.push(0);
        }
        None
    }

    /// Change `answer` as this fault does; whether the datagram is to be padded.
    fn change_answer(self, answer: &mut ControlPacket) -> bool {
        match self {
            Fault::PadsFirstAnswer => return answer.echo_sample_seq == 1,
            Fault::StaleEpochFirst => {
                let mut st = lock();
                let k = (
                    answer.header.plant_id,
                    answer.header.epoch,
                    answer.echo_sample_seq,
                );
                if let Some(i) = st.renewed.iter().position(|r| r.0 == k) {
                    answer.header.epoch = st.renewed[i].1;
                    st.renewed.remove(i);
                }
            }
            Fault::EchoesSendTime => {
                let st = lock();
                let echo = answer.echo_sample_seq;
                if let Some(t) = st.send_times.iter().rev().find(|t| t.0 == echo) {
                    answer.echo_sample_time_ns = t.1;
                }
            }
            Fault::DoneOnce if answer.flags & FLAG_DONE != 0 => lock().done_once(answer),
            Fault::ReplySeqRepeats => answer.header.seq = 1,
            Fault::ZeroProcessingTime => {
                answer.ctrl_send_ns = answer.ctrl_recv_ns;
                answer.header.send_time_ns = answer.ctrl_recv_ns;
            }
            Fault::NoDone => answer.flags &= !FLAG_DONE,
            Fault::DoneEverywhere => answer.flags |= FLAG_DONE,
            Fault::IgnoresPlantId => {
                let st = lock();
                let echo = (answer.header.epoch, answer.echo_sample_seq);
                if let Some(a) = st.plant_ids.iter().rev().find(|a| a.0 == echo) {
                    answer.header.plant_id = a.1;
                }
            }
            Fault::NoStaleCheck => {
                let mut st = lock();
                while let Some((given, own)) = st.sample_seqs.pop_front() {
                    if given == answer.echo_sample_seq {
                        answer.echo_sample_seq = own;
                        break;
                    }
                }
            }
            Fault::WaitsForApplied => lock().answered_now(answer),
            _ => {}
        }
        false
    }
}

/// What a fault does with a sample: rewritten (then sealed again and read), or read as
/// [`Fault::incoming`] returns.
enum Verdict {
    Rewritten,
    Read(Option<Vec<u8>>),
}

/// A sample's session as it was before the sample: whether there was one, its epoch,
/// its last sample seq and its address.
#[derive(Clone, Copy)]
struct Before {
    known: bool,
    epoch: u64,
    last: u64,
    addr: Option<SocketAddr>,
}

fn lock() -> std::sync::MutexGuard<'static, State> {
    STATE.lock().unwrap_or_else(|e| e.into_inner())
}

impl State {
    /// Number the sample's session as the core does (a new epoch, or a sample above the
    /// last within the largest jump); the session as it was.
    fn track_session(&mut self, s: &SensorPacket, from: SocketAddr) -> Before {
        let id = s.header.plant_id;
        let known = self.sessions.iter().position(|x| x.0 == id);
        let (epoch, last, addr) = known.map_or((0, 0, None), |i| {
            let x = self.sessions[i];
            (x.1, x.2, x.3)
        });
        let within = s.sample_seq <= last + (1 << 24);
        if s.header.epoch > epoch || (s.header.epoch == epoch && s.sample_seq > last && within) {
            let keep_addr = addr.or(Some(from));
            self.sessions.retain(|x| x.0 != id);
            if self.sessions.len() == DUE {
                self.sessions.remove(0);
            }
            self.sessions
                .push((id, s.header.epoch, s.sample_seq, keep_addr));
        }
        Before {
            known: known.is_some(),
            epoch,
            last,
            addr,
        }
    }

    /// [`Fault::RefusesGaps`]: a sample more than one above the last is not answered.
    fn refuse_gap(&mut self, s: &SensorPacket) -> Option<Vec<u8>> {
        let id = (s.header.plant_id, s.header.epoch);
        let last = self.seen.iter().find(|a| a.0 == id).map_or(0, |a| a.1);
        if last != 0 && s.sample_seq > last + 1 && s.sample_seq <= last + (1 << 24) {
            return Some(Vec::new());
        }
        if s.sample_seq > last {
            self.seen.retain(|a| a.0 != id);
            if self.seen.len() == DUE {
                self.seen.remove(0);
            }
            self.seen.push((id, s.sample_seq));
        }
        None
    }

    /// [`Fault::WaitsForApplied`]: a sample right after the last reply that reports an
    /// older answer applied is not answered.
    fn wait_for_applied(&self, s: &SensorPacket) -> Option<Vec<u8>> {
        let id = (s.header.plant_id, s.header.epoch);
        let recent = self
            .answered
            .iter()
            .find(|a| a.0 == id && a.2.elapsed() < Duration::from_millis(1));
        let applied = s.applied_sample_seq;
        // Not handed on: the core drops it as too short.
        recent
            .is_some_and(|a| applied != 0 && applied < a.1)
            .then(Vec::new)
    }

    /// [`Fault::WaitsForApplied`]: the session's last reply, and when.
    fn answered_now(&mut self, answer: &ControlPacket) {
        let id = (answer.header.plant_id, answer.header.epoch);
        self.answered.retain(|a| a.0 != id);
        if self.answered.len() == DUE {
            self.answered.remove(0);
        }
        self.answered
            .push((id, answer.echo_sample_seq, Instant::now()));
    }

    /// [`Fault::DoneOnce`]: `FLAG_DONE` cleared after a session's first answer at the goal.
    fn done_once(&mut self, answer: &mut ControlPacket) {
        let id = (answer.header.plant_id, answer.header.epoch);
        if self.done.contains(&id) {
            answer.flags &= !FLAG_DONE;
        } else {
            if self.done.len() == DUE {
                self.done.remove(0);
            }
            self.done.push(id);
        }
    }
}

/// [`Fault::AcceptsBadTag`]: a datagram whose tag fails sealed again with `k`.
fn resealed(k: &Key, bytes: &[u8]) -> Option<Vec<u8>> {
    if auth::decode(Some(k), bytes) != Err(DecodeError::BadTag) {
        return None;
    }
    let mut b = bytes[..bytes.len() - TAG_LEN].to_vec();
    auth::seal(k, &mut b);
    Some(b)
}

/// [`Fault::MigratesWithoutCookie`]: the cookie reply `pkt` replaced by the answer the
/// session would send.
fn migrated_answer(key: Option<&Key>, pkt: &mut Vec<u8>) {
    let mut st = lock();
    if let (Some(s), Some(mut c)) = (st.migrating.take(), st.last_answer) {
        c.header.plant_id = s.header.plant_id;
        c.header.epoch = s.header.epoch;
        c.header.seq += 1;
        c.echo_sample_seq = s.sample_seq;
        c.echo_sample_time_ns = s.sample_time_ns;
        c.flags = 0;
        *pkt = sealed(key, &Packet::Control(c), None);
    }
}

/// [`Fault::ShortPlans`]: the plan cut to its first point.
fn cut_plan(r: &mut ReferencePacket) {
    let mut plan = Plan::new(r.plan.start_ns, r.plan.spacing_ns);
    if let Some(first) = r.plan.points().first() {
        plan.push(*first);
    }
    r.plan = plan;
}

/// The answer remembered (for the faults that answer from the state).
fn remember_answer(answer: &ControlPacket) {
    let mut st = lock();
    let a = (
        answer.header.plant_id,
        answer.header.epoch,
        answer.echo_sample_seq,
    );
    push(&mut st.answers, a);
    st.last_answer = Some(*answer);
}

/// [`Fault::Amplifies`]: the answer as a reference packet of the most points.
fn amplified(answer: ControlPacket) -> Packet {
    let mut plan = Plan::new(0, 10_000_000);
    for _ in 0..MAX_REFERENCE_POINTS {
        plan.push(ReferencePoint::new(Pose::new(0.0, 0.0, 0.0), answer.cmd));
    }
    Packet::Reference(ReferencePacket { answer, plan })
}
