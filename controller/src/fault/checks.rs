//! The faults that skip one receive check of docs/PROTOCOL.md §8 or §9 (a malformed class,
//! an unauthenticated packet, a sealed one without a key): a datagram the check rejects is
//! taken, as the session's next sample (the last sample taken, numbered one on) when the
//! skipped check leaves nothing to read, or as it is (re-sealed) when only the check
//! stood in the way.

use proto::auth::{self, Key, TAG_LEN};
use proto::wire::{self, DecodeError, Packet, SensorPacket, KIND_REFERENCE};

/// The check a fault skips.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// The class of §8.1 (its counter name).
    Class(&'static str),
    /// §9: a plain packet to a keyed receiver.
    Unauthenticated,
    /// §9: a sealed packet to a receiver without a key (read with its tag stripped).
    SealedWithoutKey,
}

impl Check {
    /// Whether `bytes`, which decode to `got`, fail exactly this check.
    pub fn fails(self, key: Option<&Key>, bytes: &[u8], got: &Result<Packet, DecodeError>) -> bool {
        match (self, got) {
            (Check::Class("wrong_kind"), Ok(Packet::Control(_) | Packet::Reference(_))) => true,
            (Check::Class("bad_version"), Err(DecodeError::BadVersion(v))) => *v > 2,
            (Check::Class(c), Err(e)) => e.reason() == c && bytes.get(5) != Some(&KIND_REFERENCE),
            (Check::Unauthenticated, Err(DecodeError::Unauthenticated)) => true,
            (Check::SealedWithoutKey, Err(DecodeError::BadVersion(2))) => key.is_none(),
            _ => false,
        }
    }

    /// What a receiver without this check reads `bytes` as: the bytes to hand on, if any.
    pub fn taken(
        self,
        key: Option<&Key>,
        bytes: &[u8],
        last: Option<&SensorPacket>,
    ) -> Option<Vec<u8>> {
        match self {
            Check::Unauthenticated => {
                let mut b = bytes.to_vec();
                auth::seal(key?, &mut b);
                Some(b)
            }
            Check::SealedWithoutKey => {
                let mut b = bytes.get(..bytes.len().checked_sub(TAG_LEN)?)?.to_vec();
                b[4] = wire::PROTOCOL_VERSION;
                Some(b)
            }
            Check::Class(_) => {
                let mut s = *last?;
                s.sample_seq += 1;
                s.header.seq += 1;
                let mut b = Vec::with_capacity(wire::MAX_DATAGRAM);
                wire::encode(&Packet::Sensor(s), &mut b);
                if let Some(k) = key {
                    auth::seal(k, &mut b);
                }
                Some(b)
            }
        }
    }
}
