//! The cases of `ispace conformance plant` that take several samples: a command applied
//! and its round trip, timestamps, a repeated answer, numbering and `FLAG_DONE`. The
//! tester's controller and the case sequence are in [`super::plant`].

use super::case::{section as s, Report};
use super::link::ms;
use super::plant::{
    same, spacing, Controller, Sample, DONE_SILENCE, HOLD, MIN_RESEND, PERIODIC_CROSSING,
    SAMPLE_WAIT,
};
use proto::geom::Command;
use proto::wire::FLAG_DONE;
use std::time::{Duration, Instant};

/// Answer the outstanding sample after [`HOLD`] with speeds A; the next sample must apply
/// A and report that round trip (§11.3, §13).
pub(super) fn applied_and_timed(c: &mut Controller, r: &mut Report) -> Result<String, String> {
    let m = *c.log.last().ok_or("no sample")?;
    let a = Command::new(0.0, 0.005);
    std::thread::sleep(HOLD.saturating_sub(m.at.elapsed()));
    let x = c.answer(&m, a, 0);
    c.send(&x);
    let n = match c.periodic {
        None => c.sample(SAMPLE_WAIT),
        // Periodic: the samples of the ticks before the answer landed come first; the
        // first that reports the answer's round trip is the one judged.
        Some(_) => (|| {
            for _ in 0..PERIODIC_CROSSING {
                let n = c.sample(SAMPLE_WAIT)?;
                if n.p.rtt_sample_seq == m.p.sample_seq {
                    return Ok(n);
                }
            }
            Err(format!(
                "none of {PERIODIC_CROSSING} samples reports the round trip of {}",
                m.p.sample_seq
            ))
        })(),
    };
    r.check(
        "timestamps",
        s::TIMESTAMPS,
        match &n {
            Ok(n) => timestamps(&c.log, &m, n),
            Err(e) => Err(e.clone()),
        },
    );
    let n = n?;
    if n.p.applied_sample_seq != m.p.sample_seq || !same(n.p.applied, a) {
        return Err(format!(
            "next sample applies sample {} ({}, {}), not the answer to {} ({}, {})",
            n.p.applied_sample_seq, n.p.applied.v, n.p.applied.omega, m.p.sample_seq, a.v, a.omega
        ));
    }
    Ok(format!(
        "sample {} applies the answer to {}",
        n.p.sample_seq, m.p.sample_seq
    ))
}

/// §13 on the plant's samples: the RTT it reports for `m` against what the tester saw,
/// the next sample sent after the command landed, send after sampling, one clock in ns.
pub(super) fn timestamps(log: &[Sample], m: &Sample, n: &Sample) -> Result<String, String> {
    let p = n.p;
    if p.rtt_sample_seq != m.p.sample_seq {
        return Err(format!(
            "reports the RTT of sample {}, not {}",
            p.rtt_sample_seq, m.p.sample_seq
        ));
    }
    let rtt = p.last_rtt_s;
    let seen = (n.at - m.at).as_secs_f64();
    // The upper bound has room for the tester's own scheduling delays (the RTT cannot
    // exceed the spacing of the two arrivals by more than the first one's latency).
    if rtt < HOLD.as_secs_f64() || rtt > seen + 0.05 {
        return Err(format!(
            "reported RTT {:.3} ms; the tester held its answer {} and saw samples {:.3} ms apart",
            rtt * 1e3,
            ms(HOLD),
            seen * 1e3
        ));
    }
    // Stop-and-wait on the plant's own clock: the next sample leaves only after the command
    // answering the last one landed (its reading may be dated earlier, §11.1).
    let sent = (p.header.send_time_ns as f64 - m.p.sample_time_ns as f64) * 1e-9;
    if sent + 1e-6 < rtt {
        return Err(format!(
            "sample {} sent {:.3} ms after sample {} was taken, before its command landed ({:.3} ms)",
            p.sample_seq,
            sent * 1e3,
            m.p.sample_seq,
            rtt * 1e3
        ));
    }
    if let Some(b) = log
        .iter()
        .find(|s| s.p.header.send_time_ns < s.p.sample_time_ns)
    {
        return Err(format!(
            "sample {} sent before it was taken",
            b.p.sample_seq
        ));
    }
    let later = log
        .iter()
        .filter(|s| s.p.header.send_time_ns > s.p.sample_time_ns)
        .count();
    if later * 2 < log.len() {
        return Err(format!(
            "send_time_ns equals sample_time_ns in {} of {} samples: not stamped as the datagram leaves",
            log.len() - later,
            log.len()
        ));
    }
    let (a, z) = (&log[0], &log[log.len() - 1]);
    let theirs = (z.p.sample_time_ns as f64 - a.p.sample_time_ns as f64) * 1e-9;
    let ours = (z.at - a.at).as_secs_f64();
    if (theirs - ours).abs() > 0.25 {
        return Err(format!(
            "sample times advanced {theirs:.6} s while the samples arrived {ours:.6} s apart: not nanoseconds"
        ));
    }
    let mut own: Vec<u64> = log
        .iter()
        .map(|s| s.p.header.send_time_ns - s.p.sample_time_ns)
        .collect();
    own.sort_unstable();
    Ok(format!(
        "RTT {:.3} ms reported (held {}, seen {:.3} ms); next sample sent after the command landed; each sent {:.1} us (median) after taken",
        rtt * 1e3,
        ms(HOLD),
        seen * 1e3,
        own[own.len() / 2] as f64 / 1e3
    ))
}

/// A repeated answer must neither release the outstanding sample nor change the command.
pub(super) fn duplicate(c: &mut Controller, good: Command) -> Result<String, String> {
    let m = *c.log.last().ok_or("no sample")?;
    let g = c.answer(&m, good, 0);
    let bytes = c.send(&g);
    let n = c.until_applied(&m, good)?;
    c.link.send_bytes(&bytes);
    let k = c.sample(SAMPLE_WAIT)?;
    let gap = spacing(&n, &k);
    if gap < MIN_RESEND || k.p.applied_sample_seq != m.p.sample_seq {
        return Err(format!(
            "after the repeated answer to {}: sample {} came {} later, applying {}",
            m.p.sample_seq,
            k.p.sample_seq,
            ms(gap),
            k.p.applied_sample_seq
        ));
    }
    Ok(format!(
        "repeated answer to {} ignored: sample {} stayed outstanding {}",
        m.p.sample_seq,
        n.p.sample_seq,
        ms(gap)
    ))
}

/// The periodic loop (§11.5): unanswered, the plant still samples every tick: the next
/// samples are each taken within two periods (and 20 ms of scheduling) of the one before,
/// numbered one above it, applying nothing.
pub(super) fn periodic_sampling(
    c: &mut Controller,
    first: &Sample,
    period: f64,
) -> Result<String, String> {
    const N: usize = 3;
    let most = Duration::from_secs_f64(2.0 * period + 0.02);
    let mut prev = *first;
    for _ in 0..N {
        let q = c
            .sample(SAMPLE_WAIT)
            .map_err(|e| format!("unanswered: {e}"))?;
        let taken = Duration::from_nanos(q.p.sample_time_ns.saturating_sub(prev.p.sample_time_ns));
        if taken > most || q.p.sample_seq != prev.p.sample_seq + 1 || q.p.applied_sample_seq != 0 {
            return Err(format!(
                "sample {} taken {} after sample {}, with no answer between: a periodic plant \
                 samples every {} s, numbered on",
                q.p.sample_seq,
                ms(taken),
                prev.p.sample_seq,
                period
            ));
        }
        prev = q;
    }
    Ok(format!(
        "unanswered, samples {}..{} came one per tick, within {} of each other",
        first.p.sample_seq + 1,
        prev.p.sample_seq,
        ms(most)
    ))
}

/// The periodic loop's repeated answer (§11.5): the answer to a sample, applied, then a
/// newer sample's answer, applied; the first answer sent again must not displace it
/// (`superseded`).
pub(super) fn duplicate_periodic(
    c: &mut Controller,
    good: Command,
    newer: Command,
) -> Result<String, String> {
    let m = *c.log.last().ok_or("no sample")?;
    let g = c.answer(&m, good, 0);
    let bytes = c.send(&g);
    let n = c.until_applied(&m, good)?;
    let g2 = c.answer(&n, newer, 0);
    c.send(&g2);
    c.until_applied(&n, newer)?;
    c.link.send_bytes(&bytes);
    for _ in 0..3 {
        let k = c.sample(SAMPLE_WAIT)?;
        if k.p.applied_sample_seq != n.p.sample_seq || !same(k.p.applied, newer) {
            return Err(format!(
                "after the repeated answer to {}: sample {} applies the answer to {} ({}, {}), not the newer one to {}",
                m.p.sample_seq,
                k.p.sample_seq,
                k.p.applied_sample_seq,
                k.p.applied.v,
                k.p.applied.omega,
                n.p.sample_seq
            ));
        }
    }
    Ok(format!(
        "the answer to {} repeated after the answer to {}: not applied",
        m.p.sample_seq, n.p.sample_seq
    ))
}

/// Header seq rising by packet, sample_seq by one per sample.
pub(super) fn numbering(log: &[Sample]) -> Result<String, String> {
    for w in log.windows(2) {
        let (a, b) = (&w[0].p, &w[1].p);
        if b.header.seq <= a.header.seq || b.sample_seq != a.sample_seq + 1 {
            return Err(format!(
                "(seq, sample_seq) ({}, {}) followed by ({}, {})",
                a.header.seq, a.sample_seq, b.header.seq, b.sample_seq
            ));
        }
    }
    Ok(format!(
        "{} samples: header seq rising, sample_seq +1 each",
        log.len()
    ))
}

/// `FLAG_DONE` ends the run: no sample after it.
pub(super) fn done(c: &mut Controller) -> Result<String, String> {
    // The plant must still be sampling: FLAG_DONE answers a sample that just came, so a
    // plant that has already stopped or died cannot pass by its silence.
    let m = c
        .sample(SAMPLE_WAIT)
        .map_err(|e| format!("before FLAG_DONE: {e}"))?;
    let x = c.answer(&m, Command::STOP, FLAG_DONE);
    c.send(&x);
    let sent = Instant::now();
    match c.link.recv(DONE_SILENCE) {
        Some(d) => Err(format!(
            "sent {} more bytes {} after FLAG_DONE",
            d.bytes.len(),
            ms(d.at - sent)
        )),
        None => Ok(format!(
            "sample {} answered with FLAG_DONE; silent for {} after it",
            m.p.sample_seq,
            ms(DONE_SILENCE)
        )),
    }
}

/// The watchdog time of §11.4 (the default; the plant under test runs with it).
pub(super) const WATCHDOG: Duration = Duration::from_secs(1);

/// §11.4: the outstanding sample answered with a turn in place, then nothing: the plant
/// goes on sampling (resends), and once no command has been applied for the watchdog
/// time its samples report the robot stopped (command `(0, 0)`).
pub(super) fn watchdog(c: &mut Controller) -> Result<String, String> {
    let m = *c.log.last().ok_or("no sample")?;
    let go = Command::new(0.0, 0.2);
    let x = c.answer(&m, go, 0);
    c.send(&x);
    let sent = Instant::now();
    let deadline = sent + WATCHDOG + SAMPLE_WAIT;
    let (mut applied, mut n) = (false, 0);
    loop {
        let q = c
            .sample(SAMPLE_WAIT)
            .map_err(|e| format!("without answers: {e}"))?;
        n += 1;
        if q.p.applied_sample_seq == m.p.sample_seq && q.p.applied == go {
            applied = true;
        } else if applied && q.p.applied == Command::STOP {
            return Ok(format!(
                "no answer to {n} samples: the robot reported stopped {} after its last command",
                ms(q.at - sent)
            ));
        } else if !applied && q.at > sent + SAMPLE_WAIT {
            return Err("the turn in place was never reported applied".into());
        }
        if q.at > deadline {
            return Err(format!(
                "still reporting command ({}, {}) {} after it, with no command since",
                q.p.applied.v,
                q.p.applied.omega,
                ms(q.at - sent)
            ));
        }
    }
}
