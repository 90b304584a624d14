//! The cases of kind 3, the reference packet (`docs/PROTOCOL.md` §19), on the controller
//! side: a controller running the `stream` middleware answers samples with plans.

use super::controller::Exchange;
use proto::wire::bounds;
use proto::wire::reference::MAX_PLAN_SPAN_NS;

/// §19.1, §19.4 on `ex` (the answers of a session's first samples): every answer is a
/// reference packet that passes the checks of §19.2 (count, spacing, span, finite values;
/// its echo is checked by the exchange), and its plan starts at or after the sample's
/// instant and lasts at least the round trip the tester measured for it. An answer to a
/// sample reporting applying nothing (an unvalidated address, §12.3) may come without its
/// plan, as a control packet.
pub(super) fn plans(ex: &[Exchange]) -> Result<String, String> {
    let ex: Vec<&Exchange> = ex
        .iter()
        .filter(|x| x.sent.applied_sample_seq > 0 || x.reference.is_some())
        .collect();
    if ex.is_empty() {
        return Err("no sample reporting an applied answer was answered".into());
    }
    let mut shortest = f64::INFINITY;
    let mut points = (usize::MAX, 0);
    for x in &ex {
        let n = x.sent.sample_seq;
        let Some(r) = &x.reference else {
            return Err(format!(
                "sample {n} answered with a control packet, not a reference packet"
            ));
        };
        bounds::reference(r)
            .map_err(|e| format!("sample {n}: plan fails §19.2 ({})", e.reason()))?;
        let plan = &r.plan;
        let span = plan.start_ns as u128 + plan.spacing_ns as u128 * plan.len() as u128;
        if plan.spacing_ns == 0 || plan.is_empty() || span > MAX_PLAN_SPAN_NS as u128 {
            return Err(format!(
                "sample {n}: {} points every {} ns from {} ns",
                plan.len(),
                plan.spacing_ns,
                plan.start_ns
            ));
        }
        let rtt = x.answered_at - x.sent_at;
        let end = plan.end_s();
        if end < rtt.as_secs_f64() {
            return Err(format!(
                "sample {n}: plan ends {:.3} ms after the sample, before its answer came back \
                 ({:.3} ms round trip)",
                end * 1e3,
                rtt.as_secs_f64() * 1e3
            ));
        }
        shortest = shortest.min(end - rtt.as_secs_f64());
        points = (points.0.min(plan.len()), points.1.max(plan.len()));
    }
    Ok(format!(
        "{} answers, reference packets of {}..{} points, each plan from the sample's instant \
         lasting its round trip +{:.1} ms or more",
        ex.len(),
        points.0,
        points.1,
        shortest * 1e3
    ))
}
