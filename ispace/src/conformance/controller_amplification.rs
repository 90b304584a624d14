//! `amplification.budget` (docs/PROTOCOL.md §12.3): a new session whose samples report
//! applying nothing, sent back to back, is answered with at most 3 times the bytes sent,
//! and with something (a control packet is under 3 times a sample); a sample reporting
//! applying one of those answers is then answered.

use super::controller::Plant;
use proto::wire::Packet;

/// Samples of the unvalidated session.
const SAMPLES: u64 = 10;

pub(super) fn budget(p: &mut Plant) -> Result<String, String> {
    let kept = (p.plant_id, p.epoch, p.sample_seq, p.applied);
    p.begin(kept.0.wrapping_add(100), super::controller::wall_ns());
    let out = run(p);
    (p.plant_id, p.epoch, p.sample_seq, p.applied) = kept;
    out
}

fn run(p: &mut Plant) -> Result<String, String> {
    p.link.drain();
    let mut sent = 0;
    for _ in 0..SAMPLES {
        let q = p.next();
        let b = p.link.wire(&Packet::Sensor(q));
        sent += b.len();
        p.link.send_bytes(&b);
    }
    let (mut got, mut answers, mut first) = (0, 0, None);
    while let Some(r) = p.link.recv(p.link.silence()) {
        got += r.bytes.len();
        answers += 1;
        let echo = match p.link.open(&r.bytes) {
            Ok(Packet::Control(c)) => c.echo_sample_seq,
            Ok(Packet::Reference(x)) => x.answer.echo_sample_seq,
            _ => 0,
        };
        first = first.or((echo > 0).then_some(echo));
    }
    let ratio = got as f64 / sent as f64;
    if got > 3 * sent {
        return Err(format!(
            "{SAMPLES} samples applying nothing ({sent} bytes) answered with {got} bytes ({ratio:.2} times)"
        ));
    }
    let Some(echo) = first else {
        return Err(format!(
            "{SAMPLES} samples applying nothing, no answer at all (a control packet fits the budget)"
        ));
    };
    p.applied.0 = echo;
    let q = p.next();
    p.ask(&q)
        .map_err(|e| format!("after reporting applying answer {echo}: {e}"))?;
    Ok(format!(
        "{SAMPLES} samples applying nothing ({sent} bytes): {answers} answers, {got} bytes ({ratio:.2} times); then validated and answered"
    ))
}
