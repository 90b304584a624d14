//! Faults for the conformance tester's mutation matrix (docs/PROTOCOL.md §18): with
//! `plant --fault NAME` this plant differs from a correct one by exactly one documented
//! flaw, applied at its socket. Hidden from `--help`: it exists so that a test can show
//! each conformance case catching its own flaw. Set once, by `main`, before the run.

mod taken;

use proto::auth::{self, Key};
use proto::wire::{self, Packet, FLAG_DONE};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};
use taken::{Seen, Skip};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Fault {
    /// `FLAG_DONE` ignored: cleared from every command as it arrives (§14).
    IgnoresDone,
    /// Every sample's header `seq` is 1 (§4: it must rise).
    HeaderSeqRepeats,
    /// Samples numbered from 2 (§11.1: the first is 1); answers are read back in the
    /// plant's own numbering. (Numbered from 0, the first sample is out of range, §8.3,
    /// and refused as malformed: `session.start` sees that.)
    SampleSeqFromTwo,
    /// No watchdog (§11.4): the last command is held however long no answer comes.
    NoWatchdog,
    /// A wrong goal test: the plant's own goal check (§14) run with a tenth of the shared
    /// goal radius (§15), so it does not end the run at the goal.
    GoalRadiusTenth,
    /// The periodic loop run when configured for stop-and-wait (§11.5: the loop is agreed
    /// out of band): a sample every tick, answered or not.
    SamplesEveryTick,
    /// A resend repeats the unanswered sample's number and time (§11.2: a resend is a
    /// fresh sample); an answer to them is read as answering the resend.
    ResendReusesSample,
    /// Samples sent before any command arrived report their own number as
    /// `rtt_sample_seq` (§11.1: nothing is reported before the first answer).
    ReportsRttUnanswered,
    /// `send_time_ns` written as `sample_time_ns`, not as the datagram leaves (§13).
    StampsAtSampling,
    /// A command arriving more than 15 ms after its sample left is dropped as late
    /// (§11.3: the answer to the outstanding sample is taken whenever it comes).
    DropsLateCommands,
    /// An answer to an older sample taken as answering the outstanding one (§11.3).
    TakesStaleCommands,
    /// A datagram repeating the last one byte for byte taken again (§11.3).
    TakesDuplicates,
    /// The echoed sample time not compared (§11.3).
    IgnoresEchoTime,
    /// An answer echoing a sample above the last sent taken as answering it (§11.3).
    TakesUnknownSample,
    /// An answer of another epoch taken (§10.1).
    IgnoresEpoch,
    /// An answer to another plant id taken (§10.1).
    IgnoresPlantId,
    /// The §8.1 `too_short` check skipped: the datagram is read as an answer to the
    /// outstanding sample with the last command's speeds.
    TakesTooShort,
    /// The `too_long` check skipped, likewise.
    TakesTooLong,
    /// The magic not checked, likewise.
    TakesBadMagic,
    /// A future version (3 and above) read as this one, likewise (§7).
    TakesBadVersion,
    /// An unknown kind read as a command, likewise (§7).
    TakesUnknownKind,
    /// The length of the kind not checked, likewise.
    TakesBadLength,
    /// Reserved flag bits not checked, likewise.
    TakesMalformed,
    /// Non-finite values not checked, likewise (§8.3).
    TakesNonFinite,
    /// The plausibility bounds not checked, likewise (§8.3).
    TakesOutOfRange,
    /// A sensor packet read as a command, likewise.
    TakesWrongKind,
    /// With a key, a plain (version 1) packet taken as if sealed (§9).
    TakesUnauthenticated,
    /// With a key, a wrong tag ignored (§9.2).
    AcceptsBadTag,
    /// With a key, no replay window: every sealed command renumbered above the last (§9.3).
    NoReplayWindow,
    /// Without a key, a sealed (version 2) packet read with its tag stripped (§9).
    TakesSealedWithoutKey,
    /// A reference packet that fails §19.2 read as an answer, likewise (§19.2).
    TakesBadReference,
    /// A reference packet's plan ignored: only its command for now applied (§19.3).
    IgnoresPlan,
    /// The stop-and-wait loop run when configured for the periodic one (§11.5: a sample
    /// every tick, answered or not).
    WaitsForAnswers,
}

impl Fault {
    /// The check this fault skips, if it is one of those ([`taken`]).
    fn skips(self) -> Option<Skip> {
        Some(match self {
            Fault::TakesStaleCommands => Skip::Stale,
            Fault::TakesDuplicates => Skip::Duplicate,
            Fault::IgnoresEchoTime => Skip::EchoTime,
            Fault::TakesUnknownSample => Skip::UnknownSample,
            Fault::IgnoresEpoch => Skip::Epoch,
            Fault::IgnoresPlantId => Skip::PlantId,
            Fault::TakesTooShort => Skip::Class("too_short"),
            Fault::TakesTooLong => Skip::Class("too_long"),
            Fault::TakesBadMagic => Skip::Class("bad_magic"),
            Fault::TakesBadVersion => Skip::Class("bad_version"),
            Fault::TakesUnknownKind => Skip::Class("unknown_kind"),
            Fault::TakesBadLength => Skip::Class("bad_length"),
            Fault::TakesMalformed => Skip::Class("malformed"),
            Fault::TakesNonFinite => Skip::Class("non_finite"),
            Fault::TakesOutOfRange => Skip::Class("out_of_range"),
            Fault::TakesWrongKind => Skip::Class("wrong_kind"),
            Fault::TakesUnauthenticated => Skip::Unauthenticated,
            Fault::AcceptsBadTag => Skip::BadTag,
            Fault::NoReplayWindow => Skip::Replay,
            Fault::TakesSealedWithoutKey => Skip::SealedWithoutKey,
            Fault::TakesBadReference => Skip::Reference,
            _ => return None,
        })
    }
}

/// What the plant sent and took last, and when its last sample left.
static SEEN: Mutex<(Seen, Option<Instant>)> = Mutex::new((
    Seen {
        out: None,
        cmd: None,
        bytes: Vec::new(),
        renumbered: 0,
    },
    None,
));

/// What [`Fault::ResendReusesSample`] remembers: the last sample out, as numbered by the
/// plant and as sent, and the newest sample an answer echoed.
struct Resends {
    last: Option<(u64, u64, u64, u64)>,
    answered: u64,
    /// (the plant's number, the number sent) of the last samples, for the sample numbers
    /// a sample reports (applied, RTT).
    renamed: std::collections::VecDeque<(u64, u64)>,
}

static RESENDS: std::sync::Mutex<Resends> = std::sync::Mutex::new(Resends {
    last: None,
    answered: 0,
    renamed: std::collections::VecDeque::new(),
});

impl Resends {
    /// The number sample `own` was sent under.
    fn sent_as(&self, own: u64) -> u64 {
        self.renamed
            .iter()
            .rev()
            .find(|r| r.0 == own)
            .map_or(own, |r| r.1)
    }
}

/// The configuration the faulty plant runs with: `cfg` as given, or with its fault.
pub fn configure(cfg: &mut common::plant_core::PlantConfig) {
    match FAULT.get() {
        // Longer than any run: never fires.
        Some(Fault::NoWatchdog) => cfg.watchdog = 1e6,
        Some(Fault::GoalRadiusTenth) => cfg.goal_radius /= 10.0,
        Some(Fault::SamplesEveryTick) => cfg.loop_mode = common::plant_core::LoopMode::Periodic,
        Some(Fault::WaitsForAnswers) => cfg.loop_mode = common::plant_core::LoopMode::StopAndWait,
        _ => {}
    }
}

static FAULT: OnceLock<Fault> = OnceLock::new();

/// Run with `f` (the first call wins).
pub fn set(f: Fault) {
    let _ = FAULT.set(f);
}

fn reencode(key: Option<&Key>, p: &Packet) -> Vec<u8> {
    let mut b = Vec::with_capacity(wire::MAX_DATAGRAM);
    wire::encode(p, &mut b);
    if let Some(k) = key {
        auth::seal(k, &mut b);
    }
    b
}

/// A datagram from the controller as the faulty plant reads it (`None`: as it came).
pub fn incoming(key: Option<&Key>, bytes: &[u8]) -> Option<Vec<u8>> {
    let f = *FAULT.get()?;
    let got = auth::decode(key, bytes);
    {
        let mut seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
        let (s, out_at) = &mut *seen;
        let taken = f.skips().and_then(|k| s.taken(k, key, bytes, &got));
        s.bytes = bytes.to_vec();
        if let Ok(Packet::Control(c)) = &got {
            s.cmd = Some(*c);
        }
        if taken.is_some() {
            return taken;
        }
        match (f, &got) {
            (Fault::DropsLateCommands, Ok(Packet::Control(c))) => {
                let late = out_at.is_some_and(|t| t.elapsed() > Duration::from_millis(15));
                if late && s.out.is_some_and(|o| o.sample_seq == c.echo_sample_seq) {
                    // Not handed on: the core drops it as too short.
                    return Some(Vec::new());
                }
            }
            (Fault::IgnoresPlan, Ok(Packet::Reference(r))) => {
                return Some(reencode(key, &Packet::Control(r.answer)));
            }
            _ => {}
        }
    }
    if !matches!(
        f,
        Fault::IgnoresDone | Fault::SampleSeqFromTwo | Fault::ResendReusesSample
    ) {
        return None;
    }
    let mut p = auth::decode(key, bytes).ok()?;
    let answer = match &mut p {
        Packet::Control(c) => c,
        Packet::Reference(r) => &mut r.answer,
        Packet::Sensor(_) => return None,
    };
    match f {
        Fault::IgnoresDone => answer.flags &= !FLAG_DONE,
        Fault::SampleSeqFromTwo => answer.echo_sample_seq = answer.echo_sample_seq.wrapping_sub(1),
        _ => {
            let mut r = RESENDS.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((own, own_t, sent, sent_t)) = r.last {
                if (answer.echo_sample_seq, answer.echo_sample_time_ns) == (sent, sent_t) {
                    answer.echo_sample_seq = own;
                    answer.echo_sample_time_ns = own_t;
                }
            }
            r.answered = r.answered.max(answer.echo_sample_seq);
        }
    }
    Some(reencode(key, &p))
}

/// A sample (stamped, sealed with `key` if any) as the faulty plant sends it.
pub fn outgoing(key: Option<&Key>, pkt: &mut Vec<u8>) {
    let f = FAULT.get();
    if f.is_none() {
        return;
    }
    if let (
        Some(Fault::ReportsRttUnanswered | Fault::StampsAtSampling),
        Ok(Packet::Sensor(mut s)),
    ) = (f, auth::decode(key, pkt))
    {
        let seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
        if f == Some(&Fault::StampsAtSampling) {
            s.header.send_time_ns = s.sample_time_ns;
        } else if seen.0.cmd.is_none() {
            s.rtt_sample_seq = s.sample_seq;
        }
        *pkt = reencode(key, &Packet::Sensor(s));
    }
    let renumbers = matches!(
        f,
        Some(Fault::HeaderSeqRepeats | Fault::SampleSeqFromTwo | Fault::ResendReusesSample)
    );
    if let (true, Ok(Packet::Sensor(mut s))) = (renumbers, auth::decode(key, pkt)) {
        match f {
            Some(Fault::HeaderSeqRepeats) => s.header.seq = 1,
            Some(Fault::ResendReusesSample) => {
                let mut r = RESENDS.lock().unwrap_or_else(|e| e.into_inner());
                let (own, own_t) = (s.sample_seq, s.sample_time_ns);
                let resend = r
                    .last
                    .filter(|l| l.0 + 1 == own && r.answered < l.0)
                    .map(|l| (l.2, l.3));
                let (sent, sent_t) = resend.unwrap_or((own, own_t));
                r.last = Some((own, own_t, sent, sent_t));
                if r.renamed.len() == 64 {
                    r.renamed.pop_front();
                }
                r.renamed.push_back((own, sent));
                s.sample_seq = sent;
                s.sample_time_ns = sent_t;
                s.applied_sample_seq = r.sent_as(s.applied_sample_seq);
                s.rtt_sample_seq = r.sent_as(s.rtt_sample_seq);
            }
            _ => {
                let up = |n: u64| if n == 0 { 0 } else { n + 1 };
                s.sample_seq += 1;
                s.applied_sample_seq = up(s.applied_sample_seq);
                s.rtt_sample_seq = up(s.rtt_sample_seq);
            }
        }
        *pkt = reencode(key, &Packet::Sensor(s));
    }
    if let Ok(Packet::Sensor(s)) = auth::decode(key, pkt) {
        let mut seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
        seen.0.out = Some(s);
        seen.1 = Some(Instant::now());
    }
}
