//! The faults that take a command the plant must refuse (docs/PROTOCOL.md §8, §9, §10,
//! §11.3, §19.2): what a plant without the check reads the datagram as. Where the check
//! is all that stood in the way the datagram is taken as it is (its one wrong field put
//! right, or sealed again); where the skipped check leaves nothing to read (a datagram cut
//! short, a wrong magic, ...), it is read as an answer to the outstanding sample with the
//! last command's speeds.

use proto::auth::{self, Key, TAG_LEN};
use proto::wire::{self, ControlPacket, DecodeError, Header, Packet, SensorPacket};
use proto::wire::{FLAG_DONE, KIND_REFERENCE};

/// What the plant sent and took last.
#[derive(Default)]
pub struct Seen {
    /// The last sample out, as sent.
    pub out: Option<SensorPacket>,
    /// The last command that decoded.
    pub cmd: Option<ControlPacket>,
    /// The last datagram that came.
    pub bytes: Vec<u8>,
    /// The next header seq a renumbered sealed command gets.
    pub renumbered: u64,
}

/// The check a fault skips.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Skip {
    /// A malformed class of §8.1 (its counter name), for kinds 1 and 2.
    Class(&'static str),
    /// §9: a plain packet to a keyed plant, sealed again.
    Unauthenticated,
    /// §9: a sealed packet to a plant without a key, its tag stripped.
    SealedWithoutKey,
    /// §9.2: a wrong tag, sealed again.
    BadTag,
    /// §9.3: every sealed command renumbered above the last.
    Replay,
    /// §19.2: a kind 3 that fails its checks, read as an answer.
    Reference,
    /// §10: an answer of another epoch taken as the plant's.
    Epoch,
    /// §10: an answer to another plant id taken as the plant's.
    PlantId,
    /// §11.3: the echoed sample time not compared.
    EchoTime,
    /// §11.3: an answer echoing a sample above the last sent taken as answering it.
    UnknownSample,
    /// §11.3: an answer to an older sample taken as answering the outstanding one.
    Stale,
    /// §11.3: a datagram repeating the last byte for byte taken again.
    Duplicate,
}

fn reseal(key: Option<&Key>, p: &Packet) -> Vec<u8> {
    let mut b = Vec::with_capacity(wire::MAX_DATAGRAM);
    wire::encode(p, &mut b);
    if let Some(k) = key {
        auth::seal(k, &mut b);
    }
    b
}

impl Seen {
    /// An answer to the outstanding sample with the last command's speeds.
    fn answer(&self, key: Option<&Key>) -> Option<Vec<u8>> {
        let out = self.out?;
        let last = self.cmd?;
        let c = ControlPacket {
            header: Header {
                plant_id: out.header.plant_id,
                epoch: out.header.epoch,
                seq: last.header.seq + 1,
                send_time_ns: last.header.send_time_ns,
            },
            echo_sample_seq: out.sample_seq,
            echo_sample_time_ns: out.sample_time_ns,
            cmd: last.cmd,
            ctrl_recv_ns: last.ctrl_recv_ns,
            ctrl_send_ns: last.ctrl_send_ns,
            flags: last.flags & !FLAG_DONE,
        };
        Some(reseal(key, &Packet::Control(c)))
    }

    /// The datagram `bytes` (decoded as `got`) as a plant skipping `skip` reads it, or
    /// `None` when the check would not reject it.
    pub fn taken(
        &mut self,
        skip: Skip,
        key: Option<&Key>,
        bytes: &[u8],
        got: &Result<Packet, DecodeError>,
    ) -> Option<Vec<u8>> {
        let kind = bytes.get(5).copied();
        let repeat = self.bytes == bytes;
        match (skip, got) {
            (Skip::Class("wrong_kind"), Ok(Packet::Sensor(_))) => self.answer(key),
            (Skip::Class("bad_version"), Err(DecodeError::BadVersion(v))) if *v > 2 => {
                self.answer(key)
            }
            (Skip::Class("bad_version"), _) => None,
            (Skip::Class(c), Err(e)) if e.reason() == c && kind != Some(KIND_REFERENCE) => {
                self.answer(key)
            }
            (Skip::Reference, Err(_)) if kind == Some(KIND_REFERENCE) => self.answer(key),
            (Skip::Unauthenticated, Err(DecodeError::Unauthenticated)) => {
                let mut b = bytes.to_vec();
                auth::seal(key?, &mut b);
                Some(b)
            }
            (Skip::SealedWithoutKey, Err(DecodeError::BadVersion(2))) if key.is_none() => {
                let mut b = bytes.get(..bytes.len().checked_sub(TAG_LEN)?)?.to_vec();
                b[4] = wire::PROTOCOL_VERSION;
                Some(b)
            }
            (Skip::BadTag, Err(DecodeError::BadTag)) => {
                let mut b = bytes[..bytes.len() - TAG_LEN].to_vec();
                b[4] = wire::PROTOCOL_VERSION;
                auth::seal(key?, &mut b);
                Some(b)
            }
            (Skip::Replay, Ok(p)) if key.is_some() => {
                let mut p = *p;
                self.renumbered += 1;
                header(&mut p)?.seq = self.renumbered;
                Some(reseal(key, &p))
            }
            (_, Ok(p)) => {
                let out = self.out?;
                let mut p = *p;
                let c = answer(&mut p)?;
                let mine = (out.header.plant_id, out.header.epoch);
                let ok = match skip {
                    Skip::Epoch => c.header.epoch != out.header.epoch,
                    Skip::PlantId => c.header.plant_id != out.header.plant_id,
                    Skip::EchoTime => {
                        c.echo_sample_seq == out.sample_seq
                            && c.echo_sample_time_ns != out.sample_time_ns
                    }
                    Skip::UnknownSample => c.echo_sample_seq > out.sample_seq,
                    Skip::Stale => c.echo_sample_seq < out.sample_seq,
                    Skip::Duplicate => repeat,
                    _ => false,
                };
                if !ok {
                    return None;
                }
                (c.header.plant_id, c.header.epoch) = mine;
                c.echo_sample_seq = out.sample_seq;
                c.echo_sample_time_ns = out.sample_time_ns;
                Some(reseal(key, &p))
            }
            _ => None,
        }
    }
}

fn answer(p: &mut Packet) -> Option<&mut ControlPacket> {
    match p {
        Packet::Control(c) => Some(c),
        Packet::Reference(r) => Some(&mut r.answer),
        Packet::Sensor(_) => None,
    }
}

fn header(p: &mut Packet) -> Option<&mut Header> {
    match p {
        Packet::Sensor(s) => Some(&mut s.header),
        Packet::Control(c) => Some(&mut c.header),
        Packet::Reference(r) => Some(&mut r.answer.header),
    }
}
