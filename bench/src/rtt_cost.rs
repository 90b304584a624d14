//! The controller core's cost per sample when samples report a huge RTT (the protocol lets
//! `last_rtt_s` reach 3,600 s), against the same samples reporting 50 ms, per middleware:
//! the core takes a report at most at `common::controller_core::RTT_CEILING`.

use crate::util::Row;
use common::controller_core::RTT_CEILING;
use common::scenario::MiddlewareKind;
use proto::wire::{self, Packet};
use std::time::Instant;

/// Seconds per sample over `n` samples of one session moving along x at 0.3 m/s, each
/// reporting `rtt` as a new measurement.
fn per_sample(kind: MiddlewareKind, rtt: f64, n: u64) -> anyhow::Result<f64> {
    let mut c = crate::decision::core(kind, 0)?;
    let mut buf = Vec::new();
    let t0 = Instant::now();
    for k in 1..=n {
        let t = k as f64 * 0.01;
        let s = wire::samples::moving(1, k, if k > 1 { rtt } else { 0.0 });
        wire::encode(&Packet::Sensor(s), &mut buf);
        c.handle_datagram(t, 1, &buf);
        while c.poll_transmit().is_some() {}
    }
    Ok(t0.elapsed().as_secs_f64() / n as f64)
}

pub fn run(n: u64) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    for kind in [
        MiddlewareKind::STREAM,
        MiddlewareKind::GSM_PLUS,
        MiddlewareKind::REPLAY,
        MiddlewareKind::GSM,
    ] {
        let normal = per_sample(kind, 0.05, n)?;
        let ceiling = per_sample(kind, RTT_CEILING, n)?;
        let huge = per_sample(kind, 3600.0, n)?;
        let name = serde_json::to_value(kind)?;
        rows.push(
            Row::new(
                &format!(
                    "core per sample, RTT 3,600 s, {} (RTT 50 ms: {:.1} us)",
                    name.as_str().unwrap_or("?"),
                    normal * 1e6
                ),
                "<= 2x an RTT at the ceiling",
                format!("{:.1} us", huge * 1e6),
                format!("{:.1} us (RTT {RTT_CEILING} s)", ceiling * 1e6),
            )
            .ratio(huge / ceiling)
            .pass(huge <= 2.0 * ceiling),
        );
    }
    Ok(rows)
}
