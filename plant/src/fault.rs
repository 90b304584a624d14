//! Faults for the conformance tester's mutation matrix (docs/PROTOCOL.md §18): with
//! `plant --fault NAME` this plant differs from a correct one by exactly one documented
//! flaw, applied at its socket. Hidden from `--help`: it exists so that a test can show
//! each conformance case catching its own flaw. Set once, by `main`, before the run.

use proto::auth::{self, Key};
use proto::wire::{self, Packet, FLAG_DONE};
use std::sync::OnceLock;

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
    /// The periodic loop run when configured for stop-and-wait (§11.5: the loop is agreed
    /// out of band): a sample every tick, answered or not.
    SamplesEveryTick,
    /// A resend repeats the unanswered sample's number and time (§11.2: a resend is a
    /// fresh sample); an answer to them is read as answering the resend.
    ResendReusesSample,
}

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
        Some(Fault::SamplesEveryTick) => cfg.loop_mode = common::plant_core::LoopMode::Periodic,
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
    if !matches!(
        f,
        Some(Fault::HeaderSeqRepeats | Fault::SampleSeqFromTwo | Fault::ResendReusesSample)
    ) {
        return;
    }
    if let Ok(Packet::Sensor(mut s)) = auth::decode(key, pkt) {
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
}
