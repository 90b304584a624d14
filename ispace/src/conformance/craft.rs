//! Datagrams the tester builds: every malformed-datagram class of `docs/PROTOCOL.md` §8,
//! each made from a packet the receiver would otherwise accept, so that only the one
//! check under test can reject it; and forged tags.

use proto::auth::{self, Key, TAG_LEN};
use proto::wire::{self, Packet, MAX_DATAGRAM};

/// The malformed-datagram classes, by the counter name a receiver gives them.
pub const CLASSES: [&str; 10] = [
    "malformed.too_short",
    "malformed.too_long",
    "malformed.bad_magic",
    "malformed.bad_version",
    "malformed.unknown_kind",
    "malformed.bad_length",
    "malformed.malformed",
    "malformed.non_finite",
    "malformed.out_of_range",
    "malformed.wrong_kind",
];

fn plain(p: &Packet) -> Vec<u8> {
    let mut b = Vec::with_capacity(MAX_DATAGRAM);
    wire::encode(p, &mut b);
    b
}

/// `packet` broken as class `id` (one of [`CLASSES`]), sealed with `key` where the class
/// lies behind the tag check (so the tag passes and the check under test is reached);
/// `other` is a valid packet of the other kind. `None` where the class cannot apply: a
/// sensor packet of the right length has no reserved bits, so it cannot be `malformed`.
pub fn malformed(id: &str, packet: &Packet, other: &Packet, key: Option<&Key>) -> Option<Vec<u8>> {
    let sealed = |mut b: Vec<u8>| {
        if let Some(k) = key {
            auth::seal(k, &mut b);
        }
        b
    };
    let class = id.strip_prefix("malformed.")?;
    let bytes = match class {
        "too_short" => sealed(plain(packet))[..wire::HEADER_LEN - 14].to_vec(),
        "too_long" => {
            let mut b = sealed(plain(packet));
            b.resize(MAX_DATAGRAM + 1, 0);
            b
        }
        "bad_magic" => {
            let mut b = sealed(plain(packet));
            b[0] = b'X';
            b
        }
        "bad_version" => {
            // A future version (§7): not 1 (plain) nor 2 (authenticated).
            let mut b = sealed(plain(packet));
            b[4] = 3;
            b
        }
        "unknown_kind" => {
            let mut b = plain(packet);
            b[5] = 9;
            sealed(b)
        }
        "bad_length" => {
            let mut b = plain(packet);
            b.push(0);
            sealed(b)
        }
        "malformed" => {
            let Packet::Control(_) = packet else {
                return None;
            };
            let mut b = plain(packet);
            // The flags byte, last of the control packet: a reserved bit set.
            b[wire::CONTROL_LEN - 1] |= 0x80;
            sealed(b)
        }
        "non_finite" => sealed(plain(&with_value(packet, f64::NAN))),
        "out_of_range" => sealed(plain(&with_value(packet, 1e9))),
        "wrong_kind" => sealed(plain(other)),
        _ => return None,
    };
    Some(bytes)
}

/// `packet` with one real field set to `v`: the pose's `x` (sensor) or `v` (control).
fn with_value(packet: &Packet, v: f64) -> Packet {
    match *packet {
        Packet::Sensor(mut s) => {
            s.pose.x = v;
            Packet::Sensor(s)
        }
        Packet::Control(mut c) => {
            c.cmd.v = v;
            Packet::Control(c)
        }
        Packet::Reference(mut r) => {
            r.answer.cmd.v = v;
            Packet::Reference(r)
        }
    }
}

/// `packet` sealed with `key`, then its last tag byte flipped.
pub fn flipped_tag(packet: &Packet, key: &Key) -> Vec<u8> {
    let mut b = plain(packet);
    auth::seal(key, &mut b);
    let last = b.len() - 1;
    b[last] ^= 0x01;
    debug_assert!(b.len() > TAG_LEN);
    b
}

/// `packet` sealed with a key other than the session's.
pub fn foreign_tag(packet: &Packet) -> Vec<u8> {
    let other = Key::new(b"not the shared key, 0123456789").unwrap_or_else(|_| unreachable!());
    let mut b = plain(packet);
    auth::seal(&other, &mut b);
    b
}

/// `packet` encoded plain (version 1), whatever the session's key.
pub fn unsealed(packet: &Packet) -> Vec<u8> {
    plain(packet)
}

/// `packet` sealed with the document's example key (a receiver without a key must reject
/// it as an unknown version).
pub fn sealed_with_example_key(packet: &Packet) -> Vec<u8> {
    let k = Key::new(wire::vectors::EXAMPLE_KEY).unwrap_or_else(|_| unreachable!());
    let mut b = plain(packet);
    auth::seal(&k, &mut b);
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::wire::vectors::{example_control, example_sensor};
    use proto::wire::DecodeError;

    /// Each class is rejected by our own receiver for exactly its reason, keyed and not.
    #[test]
    fn each_class_is_rejected_for_its_own_reason() {
        let key = Key::new(b"0123456789abcdef0123456789abcdef").unwrap();
        let (s, c) = (
            Packet::Sensor(example_sensor()),
            Packet::Control(example_control()),
        );
        for k in [None, Some(&key)] {
            for (p, other) in [(&s, &c), (&c, &s)] {
                for id in CLASSES {
                    let Some(b) = malformed(id, p, other, k) else {
                        assert!(matches!(p, Packet::Sensor(_)) && id == "malformed.malformed");
                        continue;
                    };
                    let got = auth::decode(k, &b);
                    let reason = id.strip_prefix("malformed.").unwrap();
                    match got {
                        Err(e) => assert_eq!(e.reason(), reason, "{id} keyed {}", k.is_some()),
                        // Wrong kind decodes; the session drops it.
                        Ok(q) => assert_eq!((reason, &q), ("wrong_kind", other)),
                    }
                }
            }
            if let Some(k) = k {
                assert_eq!(auth::open(k, &flipped_tag(&s, k)), Err(DecodeError::BadTag));
                assert_eq!(auth::open(k, &foreign_tag(&s)), Err(DecodeError::BadTag));
                assert_eq!(
                    auth::open(k, &unsealed(&s)),
                    Err(DecodeError::Unauthenticated)
                );
            } else {
                let e = wire::decode(&sealed_with_example_key(&s)).unwrap_err();
                assert_eq!(e, DecodeError::BadVersion(2));
            }
        }
    }
}
