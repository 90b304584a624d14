//! The wire protocol: packet types in checked form and the one bincode codec.
//! The byte layout is documented in `docs/PROTOCOL.md`.
//!
//! * [`codec`]: bincode options and the wire-form structs (private to the crate).
//! * [`bounds`]: the plausibility bounds applied after decoding.
//! * [`vectors`]: the document's test vectors.
//! * [`stamp_send`]: the send time written as a datagram leaves.
//!
//! Decoding is a fixed pipeline: length bounds (`TooShort` / `TooLong`) -> magic ->
//! version -> kind -> exact length for the kind (`BadLength`; a reference packet's length
//! must be its fixed part plus whole points, and then match its `count`) -> bincode
//! (`Malformed`) -> validation (`NonFinite`, `OutOfRange`). No input panics.
//!
//! The session cores see only the checked types below; the wire-form structs live behind
//! `encode`/`decode`.

pub mod bounds;
pub(crate) mod codec;
pub mod reference;
pub mod samples;
pub mod vectors;

#[cfg(test)]
mod fuzz;
#[cfg(test)]
mod reference_tests;
#[cfg(test)]
mod tests;

use bincode::Options;

use crate::geom::{Command, Pose};
pub use reference::{
    Plan, ReferencePacket, ReferencePoint, MAX_REFERENCE_POINTS, REFERENCE_HEAD_LEN,
    REFERENCE_POINT_LEN,
};

/// Largest datagram either side ever sends or accepts: a full reference packet, sealed
/// (1,329 bytes), with room to spare, within one Ethernet frame (1,472 bytes of UDP
/// payload).
pub const MAX_DATAGRAM: usize = 1400;

/// First four bytes of every packet.
pub const MAGIC: [u8; 4] = *b"iSPc";
/// Protocol version byte (offset 4).
pub const PROTOCOL_VERSION: u8 = 1;
/// Kind byte (offset 5) of a [`SensorPacket`].
pub const KIND_SENSOR: u8 = 1;
/// Kind byte (offset 5) of a [`ControlPacket`].
pub const KIND_CONTROL: u8 = 2;
/// Kind byte (offset 5) of a [`ReferencePacket`] (optional kind of version 1,
/// docs/PROTOCOL.md §19).
pub const KIND_REFERENCE: u8 = 3;
/// Header length (bytes): magic 4, version 1, kind 1, plant_id 4, epoch 8, seq 8,
/// send_time_ns 8.
pub const HEADER_LEN: usize = 34;
/// Total length of a sensor datagram (bytes): header + 96 payload bytes.
pub const SENSOR_LEN: usize = HEADER_LEN + 96;
/// Total length of a control datagram (bytes): header + 49 payload bytes.
pub const CONTROL_LEN: usize = HEADER_LEN + 49;

/// Fields common to every packet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Header {
    pub plant_id: u32,
    /// Chosen by the plant at start; a new epoch means a new session.
    pub epoch: u64,
    /// Per-sender, per-epoch packet sequence number (starts at 1).
    pub seq: u64,
    /// Sender's clock at send, nanoseconds since the sender's own origin.
    pub send_time_ns: u64,
}

/// Plant -> controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorPacket {
    pub header: Header,
    /// Sample sequence number (starts at 1, increases by one per sample).
    pub sample_seq: u64,
    /// Plant clock at the sampling instant (ns).
    pub sample_time_ns: u64,
    pub pose: Pose,
    /// Sample seq the applied command answered (0 = none yet) and its values.
    pub applied_sample_seq: u64,
    pub applied: Command,
    /// Measured wheel speeds `[w_r, w_l]` (rad/s).
    pub wheel_speeds: [f64; 2],
    /// Sample seq of the last RTT measurement (0 = none) and that RTT (s).
    pub rtt_sample_seq: u64,
    pub last_rtt_s: f64,
}

/// Flag in [`ControlPacket::flags`]: the controller considers the path completed.
pub const FLAG_DONE: u8 = 1;

/// Controller -> plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlPacket {
    pub header: Header,
    /// The sample this command answers, echoed.
    pub echo_sample_seq: u64,
    pub echo_sample_time_ns: u64,
    pub cmd: Command,
    /// Controller clock when the sample arrived and when this reply left (ns).
    pub ctrl_recv_ns: u64,
    pub ctrl_send_ns: u64,
    pub flags: u8,
}

/// A decoded packet. The reference packet holds its plan inline (1.3 kB): decoding never
/// allocates, whatever the input, and packets stay `Copy`.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Packet {
    Sensor(SensorPacket),
    Control(ControlPacket),
    Reference(ReferencePacket),
}

impl Packet {
    /// The answer to a sample a downlink packet carries: a control packet, or the control
    /// part of a reference packet.
    pub fn answer(&self) -> Option<&ControlPacket> {
        match self {
            Packet::Control(c) => Some(c),
            Packet::Reference(r) => Some(&r.answer),
            Packet::Sensor(_) => None,
        }
    }
}

/// Why a datagram was rejected. Each maps to a counter name via [`DecodeError::reason`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("datagram too short")]
    TooShort,
    #[error("datagram too long")]
    TooLong,
    #[error("bad magic")]
    BadMagic,
    #[error("unsupported protocol version {0}")]
    BadVersion(u8),
    #[error("unknown packet kind {0}")]
    UnknownKind(u8),
    #[error("length does not match kind")]
    BadLength,
    #[error("non-finite value")]
    NonFinite,
    #[error("value out of range")]
    OutOfRange,
    #[error("undecodable")]
    Malformed,
    /// A plain packet where an authenticated one is required (see [`crate::auth`]).
    #[error("unauthenticated packet")]
    Unauthenticated,
    /// The HMAC tag does not match (forged or modified).
    #[error("bad authentication tag")]
    BadTag,
}

impl DecodeError {
    /// Short snake_case counter name.
    pub fn reason(&self) -> &'static str {
        match self {
            DecodeError::TooShort => "too_short",
            DecodeError::TooLong => "too_long",
            DecodeError::BadMagic => "bad_magic",
            DecodeError::BadVersion(_) => "bad_version",
            DecodeError::UnknownKind(_) => "unknown_kind",
            DecodeError::BadLength => "bad_length",
            DecodeError::NonFinite => "non_finite",
            DecodeError::OutOfRange => "out_of_range",
            DecodeError::Malformed => "malformed",
            DecodeError::Unauthenticated => "unauthenticated",
            DecodeError::BadTag => "bad_tag",
        }
    }
}

/// Encode a packet into `buf` (cleared first). Never fails for a checked packet.
///
/// Never panics and allocates only if `buf` must grow (reuse one buffer per socket).
/// Values are written as given; a packet that [`validate`] would reject (e.g. NaN) is
/// still encoded, and the receiver drops it. Undefined `flags` bits are not sent.
pub fn encode(packet: &Packet, buf: &mut Vec<u8>) {
    buf.clear();
    let written = match packet {
        Packet::Sensor(p) => {
            buf.reserve(SENSOR_LEN);
            codec::options().serialize_into(&mut *buf, &codec::WireSensor::from(p))
        }
        Packet::Control(p) => {
            buf.reserve(CONTROL_LEN);
            codec::options().serialize_into(&mut *buf, &codec::WireControl::from(p))
        }
        Packet::Reference(p) => codec::encode_reference(p, buf),
    };
    // Unreachable (fixed-size structs well under the limit, and Vec writes cannot fail),
    // but never leave half a packet behind.
    if written.is_err() {
        buf.clear();
    }
}

/// Decode and validate one datagram.
pub fn decode(bytes: &[u8]) -> Result<Packet, DecodeError> {
    if bytes.len() < HEADER_LEN {
        return Err(DecodeError::TooShort);
    }
    if bytes.len() > MAX_DATAGRAM {
        return Err(DecodeError::TooLong);
    }
    if bytes.get(0..4) != Some(&MAGIC[..]) {
        return Err(DecodeError::BadMagic);
    }
    let version = bytes.get(4).copied().unwrap_or(0);
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::BadVersion(version));
    }
    let kind = bytes.get(5).copied().unwrap_or(0);
    let fits = match kind {
        KIND_SENSOR => bytes.len() == SENSOR_LEN,
        KIND_CONTROL => bytes.len() == CONTROL_LEN,
        KIND_REFERENCE => reference_points(bytes.len()).is_some(),
        other => return Err(DecodeError::UnknownKind(other)),
    };
    if !fits {
        return Err(DecodeError::BadLength);
    }
    let packet = match kind {
        KIND_SENSOR => {
            let w: codec::WireSensor = codec::options()
                .deserialize(bytes)
                .map_err(|_| DecodeError::Malformed)?;
            Packet::Sensor(w.unchecked())
        }
        KIND_CONTROL => {
            let w: codec::WireControl = codec::options()
                .deserialize(bytes)
                .map_err(|_| DecodeError::Malformed)?;
            Packet::Control(w.unchecked())
        }
        _ => Packet::Reference(codec::decode_reference(bytes)?),
    };
    validate(&packet)?;
    Ok(packet)
}

/// The validation [`decode`] applies, for senders that want to check before sending.
pub fn validate(packet: &Packet) -> Result<(), DecodeError> {
    match packet {
        Packet::Sensor(p) => bounds::sensor(p),
        Packet::Control(p) => bounds::control(p),
        Packet::Reference(p) => bounds::reference(p),
    }
}

/// The number of points a reference datagram of `len` bytes carries, if that is a
/// reference packet's length (`REFERENCE_HEAD_LEN + 20 n`, `n <= MAX_REFERENCE_POINTS`).
pub fn reference_points(len: usize) -> Option<usize> {
    let body = len.checked_sub(REFERENCE_HEAD_LEN)?;
    let n = body / REFERENCE_POINT_LEN;
    (body % REFERENCE_POINT_LEN == 0 && n <= MAX_REFERENCE_POINTS).then_some(n)
}

/// Write the instant a datagram leaves into the encoded plain packet `buf` (the caller
/// calls it as it hands the datagram to the socket): the header's `send_time_ns` and, in a
/// control packet, `ctrl_send_ns` (never below its `ctrl_recv_ns`), both `send_ns` on the
/// sender's clock (`docs/PROTOCOL.md`, "Timestamps"). Returns false, leaving `buf`
/// unchanged, if it does not hold a plain packet of this version.
pub fn stamp_send(buf: &mut [u8], send_ns: u64) -> bool {
    let opts = codec::options();
    let written = match buf.get(5).copied() {
        _ if buf.len() < HEADER_LEN || buf[0..4] != MAGIC || buf[4] != PROTOCOL_VERSION => {
            return false
        }
        Some(KIND_SENSOR) => match opts.deserialize::<codec::WireSensor>(buf) {
            Ok(mut w) => {
                w.header.send_time_ns = send_ns;
                opts.serialize_into(&mut *buf, &w)
            }
            Err(_) => return false,
        },
        Some(KIND_CONTROL) => match opts.deserialize::<codec::WireControl>(buf) {
            Ok(mut w) => {
                let at = send_ns.max(w.ctrl_recv_ns);
                w.header.send_time_ns = at;
                w.ctrl_send_ns = at;
                opts.serialize_into(&mut *buf, &w)
            }
            Err(_) => return false,
        },
        // The reference packet's fixed part starts with the control packet's layout.
        Some(KIND_REFERENCE) if reference_points(buf.len()).is_some() => {
            let head = &mut buf[..CONTROL_LEN];
            match opts.deserialize::<codec::WireControl>(&*head) {
                Ok(mut w) => {
                    let at = send_ns.max(w.ctrl_recv_ns);
                    w.header.send_time_ns = at;
                    w.ctrl_send_ns = at;
                    opts.serialize_into(head, &w)
                }
                Err(_) => return false,
            }
        }
        _ => return false,
    };
    written.is_ok()
}

/// Convert seconds on a local clock to the wire's nanoseconds (saturating at 0).
pub fn secs_to_ns(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}
