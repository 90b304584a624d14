//! Ready-made valid values for tests (the cross-process tests here and the controller
//! crate's own, as a dev-dependency): a sensor packet of a robot at rest and a controller
//! configuration on a builtin path. Plain constructors, no I/O.

use common::controller_core::{ControllerConfig, TrackerKind};
use common::gsm::GsmConfig;
use common::middleware::MiddlewareSpec;
use common::path::Path;
use common::scenario::MiddlewareKind;
use common::tracker::QcParams;
use common::ugv::UgvParams;
use proto::geom::{Command, Pose};
use proto::wire::{self, Header, Packet, SensorPacket};
use std::sync::Arc;

/// A valid sensor packet: plant `plant_id` of session `epoch`, its `seq`-th sample (packet
/// and sample numbers both `seq`, times `seq` ns), at the origin, stopped, no RTT measured.
pub fn sensor_at_rest(plant_id: u32, epoch: u64, seq: u64) -> SensorPacket {
    SensorPacket {
        header: Header {
            plant_id,
            epoch,
            seq,
            send_time_ns: seq,
        },
        sample_seq: seq,
        sample_time_ns: seq,
        pose: Pose::new(0.0, 0.0, 0.0),
        applied_sample_seq: 0,
        applied: Command::STOP,
        wheel_speeds: [0.0, 0.0],
        rtt_sample_seq: 0,
        last_rtt_s: 0.0,
    }
}

/// `p` on the wire.
pub fn encoded(p: &Packet) -> Vec<u8> {
    let mut b = Vec::new();
    wire::encode(p, &mut b);
    b
}

/// The controller of chapter 5 (QC tracker, GSM with the 2-D gain table, the ANA2 robot's
/// wheels) on the builtin path `path`, serving up to `max_sessions` plants.
pub fn controller_config(path: &str, max_sessions: usize) -> Option<ControllerConfig> {
    let robot = UgvParams::ana2();
    Some(ControllerConfig {
        path: Arc::new(Path::builtin(path).ok()?),
        tracker: TrackerKind::Qc(QcParams::chapter5()),
        gsm: GsmConfig::preset("gsm").ok()?,
        middleware: MiddlewareSpec::new(MiddlewareKind::GSM),
        drive: common::ugv::DiffDrive::of(&robot),
        goal_radius: 0.05,
        max_sessions,
        session_idle: 30.0,
        limits: Default::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixtures_are_valid() {
        let p = Packet::Sensor(sensor_at_rest(3, 9, 5));
        assert_eq!(wire::decode(&encoded(&p)), Ok(p));
        assert!(controller_config("turn90", 4).is_some());
        assert!(controller_config("no such path", 4).is_none());
    }
}
