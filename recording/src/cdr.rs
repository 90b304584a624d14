//! CDR as ROS 2 writes it: the 4-byte encapsulation header of little-endian plain CDR,
//! then the message by the `cdr-encoding` crate (the one `ros2-client` uses).

use crate::RecordError;
use byteorder::LittleEndian;

/// The encapsulation header of little-endian CDR (`CDR_LE`).
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// `msg` as a ROS 2 CDR payload.
pub fn encode<T: serde::Serialize>(msg: &T) -> Result<Vec<u8>, RecordError> {
    let mut buf = Vec::with_capacity(128);
    buf.extend_from_slice(&CDR_LE);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut buf, msg)
        .map_err(|e| RecordError::Encode(e.to_string()))?;
    Ok(buf)
}

/// `msg` as a ROS 2 CDR payload in `buf` (cleared first; its capacity kept).
pub fn encode_into<T: serde::Serialize>(buf: &mut Vec<u8>, msg: &T) -> Result<(), RecordError> {
    buf.clear();
    buf.extend_from_slice(&CDR_LE);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *buf, msg)
        .map_err(|e| RecordError::Encode(e.to_string()))
}

/// Decode a ROS 2 CDR payload (little-endian).
pub fn decode<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, RecordError> {
    match data {
        [0x00, 0x01, _, _, body @ ..] => cdr_encoding::from_bytes::<T, LittleEndian>(body)
            .map(|(v, _)| v)
            .map_err(|e| RecordError::Encode(e.to_string())),
        _ => Err(RecordError::Encode("not little-endian CDR".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, PoseStamped, Time};

    #[test]
    fn a_pose_round_trips_with_ros2_alignment() {
        let m = PoseStamped {
            header: Header {
                stamp: Time { sec: 3, nanosec: 5 },
                frame_id: "plant_1/base_link".into(),
            },
            pose: crate::msgs::Pose::planar(proto::geom::Pose {
                x: 1.0,
                y: -2.0,
                phi: 0.5,
            }),
        };
        let b = encode(&m).unwrap();
        // Encapsulation 4, then (aligned from there) stamp 8 + string 4 + 18 = 30, padded
        // to 32 for the 7 doubles.
        assert_eq!(b.len(), 4 + 32 + 7 * 8);
        assert_eq!(&b[12..16], &18u32.to_le_bytes());
        let back: PoseStamped = decode(&b).unwrap();
        assert_eq!(back, m);
        assert!((back.pose.orientation.yaw() - 0.5).abs() < 1e-12);
    }
}
