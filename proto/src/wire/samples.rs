//! Synthetic sensor samples for load generators, benchmarks and tests: sample `k` (from 1)
//! of one plant in epoch 1 at T = 10 ms, the previous sample's command applied.

use super::{Header, SensorPacket};
use crate::geom::{Command, Pose};

/// Sample `k` of plant `plant_id` moving along x at 0.3 m/s (pose `0.3 * k * T`, wheels at
/// 10 rad/s), sent at its sample time and reporting `last_rtt_s` for sample `k - 1`.
pub fn moving(plant_id: u32, k: u64, last_rtt_s: f64) -> SensorPacket {
    SensorPacket {
        header: Header {
            plant_id,
            epoch: 1,
            seq: k,
            send_time_ns: k * 10_000_000,
        },
        sample_seq: k,
        sample_time_ns: k * 10_000_000,
        pose: Pose::new(0.3 * (k as f64 * 0.01), 0.0, 0.0),
        applied_sample_seq: k.saturating_sub(1),
        applied: Command::new(0.3, 0.0),
        wheel_speeds: [0.3 / 0.03, 0.3 / 0.03],
        rtt_sample_seq: k.saturating_sub(1),
        last_rtt_s,
    }
}

/// Sample `k` of plant `plant_id` at rest at the origin though commanded (0.2, 0) (wheels
/// at 6 rad/s), header time `k` ns, reporting `last_rtt_s` for sample `k - 1`: what the
/// unkeyed attacks send, encoded.
pub fn at_rest(plant_id: u32, k: u64, last_rtt_s: f64) -> Vec<u8> {
    let mut b = Vec::new();
    super::encode(
        &super::Packet::Sensor(SensorPacket {
            header: Header {
                plant_id,
                epoch: 1,
                seq: k,
                send_time_ns: k,
            },
            sample_seq: k,
            sample_time_ns: k * 10_000_000,
            pose: Pose::new(0.0, 0.0, 0.0),
            applied_sample_seq: k.saturating_sub(1),
            applied: Command::new(0.2, 0.0),
            wheel_speeds: [6.0, 6.0],
            rtt_sample_seq: k.saturating_sub(1),
            last_rtt_s,
        }),
        &mut b,
    );
    b
}

/// Sample `sample_seq` of the session `header` names, taken at the header's send time at
/// `pose`, with `applied` (its sample seq and its speeds) the command in force, and neither
/// wheel speeds nor an RTT: what the conformance tester's and the fuzzer's plants send.
pub fn probe(header: Header, sample_seq: u64, pose: Pose, applied: (u64, Command)) -> SensorPacket {
    SensorPacket {
        header,
        sample_seq,
        sample_time_ns: header.send_time_ns,
        pose,
        applied_sample_seq: applied.0,
        applied: applied.1,
        wheel_speeds: [0.0, 0.0],
        rtt_sample_seq: 0,
        last_rtt_s: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{decode, encode, Packet};

    #[test]
    fn both_samples_pass_every_check_and_say_what_they_are_given() {
        let mut b = Vec::new();
        encode(&Packet::Sensor(super::moving(7, 3, 0.05)), &mut b);
        let Ok(Packet::Sensor(m)) = decode(&b) else {
            panic!("the moving sample does not decode");
        };
        assert_eq!(
            (m.header.plant_id, m.sample_seq, m.applied_sample_seq),
            (7, 3, 2)
        );
        assert_eq!((m.pose.x, m.last_rtt_s), (0.3 * (3.0 * 0.01), 0.05));
        let Ok(Packet::Sensor(r)) = decode(&super::at_rest(2, 1, 3600.0)) else {
            panic!("the sample at rest does not decode");
        };
        assert_eq!(
            (r.header.plant_id, r.rtt_sample_seq, r.last_rtt_s),
            (2, 0, 3600.0)
        );
    }
}
