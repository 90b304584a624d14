//! The controller core's cost per sample when samples report a huge RTT (the protocol lets
//! `last_rtt_s` reach 3,600 s), against the same samples reporting 50 ms, per middleware:
//! the core takes a report at most at `common::controller_core::RTT_CEILING`.

use crate::util::Row;
use common::controller_core::{ControllerConfig, ControllerCore, TrackerKind, RTT_CEILING};
use common::gsm::GsmConfig;
use common::middleware::MiddlewareSpec;
use common::path::Path;
use common::scenario::MiddlewareKind;
use common::tracker::QcParams;
use common::ugv::UgvParams;
use proto::geom::{Command, Pose};
use proto::wire::{self, Header, Packet, SensorPacket};
use std::sync::Arc;
use std::time::Instant;

fn core(kind: MiddlewareKind) -> anyhow::Result<ControllerCore<u32>> {
    let robot = UgvParams::ana2();
    Ok(ControllerCore::new(ControllerConfig {
        path: Arc::new(Path::builtin("turn90")?),
        tracker: TrackerKind::Qc(QcParams::chapter5()),
        gsm: GsmConfig::preset(kind.gsm_preset())?,
        middleware: MiddlewareSpec::new(kind),
        drive: common::ugv::DiffDrive::of(&robot),
        goal_radius: 0.05,
        max_sessions: 16,
        session_idle: 30.0,
        limits: Default::default(),
    }))
}

/// Seconds per sample over `n` samples of one session moving along x at 0.3 m/s, each
/// reporting `rtt` as a new measurement.
fn per_sample(kind: MiddlewareKind, rtt: f64, n: u64) -> anyhow::Result<f64> {
    let mut c = core(kind)?;
    let mut buf = Vec::new();
    let t0 = Instant::now();
    for k in 1..=n {
        let t = k as f64 * 0.01;
        let s = SensorPacket {
            header: Header {
                plant_id: 1,
                epoch: 1,
                seq: k,
                send_time_ns: k * 10_000_000,
            },
            sample_seq: k,
            sample_time_ns: k * 10_000_000,
            pose: Pose::new(0.3 * t, 0.0, 0.0),
            applied_sample_seq: k - 1,
            applied: Command::new(0.3, 0.0),
            wheel_speeds: [0.3 / 0.03, 0.3 / 0.03],
            rtt_sample_seq: k - 1,
            last_rtt_s: if k > 1 { rtt } else { 0.0 },
        };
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
