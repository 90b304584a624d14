//! The fuzzer's mutations: each datagram is derived from a valid packet of a session by
//! one seeded choice, so a run is the same datagrams for the same seed. The classes (the
//! report counts each): a field set to an edge value and the packet sealed again (it
//! passes the tag, so the receiver's checks after it are reached), a length cut or
//! grown, bits flipped, random bytes, the magic, version or kind byte overwritten, a
//! tag broken, stripped or made with another key, a datagram sent earlier sent again,
//! and per side a kind of its own (a reference packet with a random plan towards a
//! plant, a sample with a forged cookie or a cookie reply with random fields).

use proto::auth::{self, Key, TAG_LEN};
use proto::cookie::{self, Cookie, CookieReply, COOKIE_LEN};
use proto::geom::{Command, Pose};
use proto::wire::{
    self, ControlPacket, Packet, Plan, ReferencePacket, ReferencePoint, SensorPacket, MAX_DATAGRAM,
    MAX_REFERENCE_POINTS,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

/// Datagrams remembered for the `replay` class.
const HISTORY: usize = 64;

/// The seeded source of every choice the fuzzer makes.
pub struct Mutator {
    pub rng: ChaCha8Rng,
    key: Option<Arc<Key>>,
    history: VecDeque<Vec<u8>>,
    /// Datagrams made, by class.
    pub made: BTreeMap<&'static str, u64>,
    /// Plant ids a field mutation may give (never the probe's).
    plant_ids: [u32; 4],
    /// Largest header `seq` a field mutation gives (towards a keyed plant, whose replay
    /// window a sealed seq of 2^64 - 1 would close for good: the fuzzer's own answers
    /// then number above it).
    pub seq_cap: u64,
}

impl Mutator {
    pub fn new(seed: u64, key: Option<Arc<Key>>, plant_ids: [u32; 4]) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            key,
            history: VecDeque::with_capacity(HISTORY),
            made: BTreeMap::new(),
            plant_ids,
            seq_cap: u64::MAX,
        }
    }

    /// Remember a datagram sent (for `replay`).
    pub fn remember(&mut self, bytes: &[u8]) {
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(bytes.to_vec());
    }

    fn seal(&self, p: &Packet, cookie: Option<&Cookie>) -> Vec<u8> {
        let mut b = Vec::with_capacity(MAX_DATAGRAM);
        wire::encode(p, &mut b);
        if let Some(k) = &self.key {
            auth::seal_with_cookie(k, cookie, &mut b);
        }
        b
    }

    /// `n` mutants of `base` (sealed with `cookie` if any), each remembered and handed to
    /// `send`; `spread`: 50 us apart instead of back to back.
    pub fn burst(
        &mut self,
        base: &Packet,
        cookie: Option<&Cookie>,
        n: u32,
        spread: bool,
        mut send: impl FnMut(&[u8]),
    ) -> u64 {
        for _ in 0..n {
            let b = self.mutant(base, cookie);
            self.remember(&b);
            send(&b);
            if spread {
                std::thread::sleep(std::time::Duration::from_micros(50));
            }
        }
        u64::from(n)
    }

    /// A mutant of `base` (a valid packet of the session, sealed with `cookie` if any).
    pub fn mutant(&mut self, base: &Packet, cookie: Option<&Cookie>) -> Vec<u8> {
        let valid = self.seal(base, cookie);
        let class = match self.rng.gen_range(0..100) {
            0..=39 => "field",
            40..=47 => "truncate",
            48..=53 => "extend",
            54..=63 => "bitflip",
            64..=69 => "random",
            70..=75 => "header_byte",
            76..=83 => "tag",
            84..=91 if !self.history.is_empty() => "replay",
            _ => "own_kind",
        };
        *self.made.entry(class).or_insert(0) += 1;
        match class {
            "field" => {
                let p = self.field(base);
                self.seal(&p, cookie)
            }
            "truncate" => {
                let n = self.rng.gen_range(0..valid.len());
                valid[..n].to_vec()
            }
            "extend" => {
                let mut b = valid;
                let n = self
                    .rng
                    .gen_range(1..=MAX_DATAGRAM + 64 - b.len().min(MAX_DATAGRAM));
                for _ in 0..n {
                    b.push(self.rng.gen());
                }
                b
            }
            "bitflip" => {
                // Not in the plant id (offset 6, 4 bytes): the ids a mutant gives are few,
                // so what the peer keeps per plant stays bounded and the memory check
                // sees leaks, not a table filling (a flood of plant ids is a load test).
                let mut b = valid;
                for _ in 0..self.rng.gen_range(1..=3) {
                    let mut i = self.rng.gen_range(0..b.len() - 4);
                    if i >= 6 {
                        i += 4;
                    }
                    b[i] ^= 1 << self.rng.gen_range(0..8);
                }
                b
            }
            "random" => {
                let n = self.rng.gen_range(0..=MAX_DATAGRAM + 8);
                (0..n).map(|_| self.rng.gen()).collect()
            }
            "header_byte" => {
                let mut b = valid;
                let i = self.rng.gen_range(0..6);
                b[i] = self.rng.gen();
                b
            }
            "tag" => self.tag(base, valid),
            "replay" => {
                let i = self.rng.gen_range(0..self.history.len());
                self.history[i].clone()
            }
            _ => self.own_kind(base, valid),
        }
    }

    /// A tag broken (one byte flipped), stripped, or made with another key; without a key,
    /// a tag added.
    fn tag(&mut self, base: &Packet, mut valid: Vec<u8>) -> Vec<u8> {
        let mut plain = Vec::with_capacity(MAX_DATAGRAM);
        wire::encode(base, &mut plain);
        match (self.key.is_some(), self.rng.gen_range(0..3)) {
            (true, 0) => {
                let i = valid.len() - 1 - self.rng.gen_range(0..TAG_LEN);
                valid[i] ^= 0x40;
                valid
            }
            (true, 1) => plain,
            _ => {
                let other = Key::new(b"a key the session does not share!").expect("key");
                auth::seal(&other, &mut plain);
                plain
            }
        }
    }

    /// Towards a plant: a reference packet with a random plan, or a cookie reply with
    /// random fields. Towards a controller: a sample with a forged cookie, or a cookie
    /// reply (a kind the controller never takes).
    fn own_kind(&mut self, base: &Packet, valid: Vec<u8>) -> Vec<u8> {
        let answer = match base {
            Packet::Control(c) => Some(*c),
            Packet::Reference(r) => Some(r.answer),
            Packet::Sensor(_) => None,
        };
        let (plant_id, epoch, seq) = match base {
            Packet::Sensor(s) => (s.header.plant_id, s.header.epoch, s.sample_seq),
            Packet::Control(c) => (c.header.plant_id, c.header.epoch, c.echo_sample_seq),
            Packet::Reference(r) => (
                r.answer.header.plant_id,
                r.answer.header.epoch,
                r.answer.echo_sample_seq,
            ),
        };
        match (answer, self.rng.gen_range(0..2)) {
            (Some(a), 0) => {
                let p = self.reference(a);
                self.seal(&p, None)
            }
            (_, r) => {
                let Some(k) = self.key.clone() else {
                    // Unkeyed: a cookie reply is an unknown version here.
                    let mut b = valid;
                    b[4] = 2;
                    return b;
                };
                if answer.is_none() && r == 0 {
                    let c = self.rng.gen::<[u8; COOKIE_LEN]>();
                    return self.seal(base, Some(&c));
                }
                let reply = CookieReply {
                    plant_id: if self.rng.gen() {
                        plant_id
                    } else {
                        self.rng.gen()
                    },
                    epoch: if self.rng.gen() {
                        epoch
                    } else {
                        self.rng.gen()
                    },
                    echo_sample_seq: self.u64_edge(seq),
                    cookie: self.rng.gen::<[u8; COOKIE_LEN]>(),
                };
                cookie::reply(&k, &reply, self.rng.gen())
            }
        }
    }

    /// A reference packet answering like `a`, with a plan of random count, spacing and
    /// points (some not finite).
    fn reference(&mut self, mut a: ControlPacket) -> Packet {
        a.flags &= !wire::FLAG_DONE;
        let spacing = match self.rng.gen_range(0..4) {
            0 => 0,
            1 => u32::MAX,
            _ => self.rng.gen_range(1..100_000_000),
        };
        let start = self.u64_edge(a.echo_sample_time_ns);
        let mut plan = Plan::new(start, spacing);
        for _ in 0..self.rng.gen_range(0..=MAX_REFERENCE_POINTS) {
            let pose = Pose::new(self.f64_edge(0.0), self.f64_edge(0.0), self.f64_edge(0.0));
            let cmd = Command::new(self.f64_edge(0.0), self.f64_edge(0.0));
            plan.push(ReferencePoint::new(pose, cmd));
        }
        Packet::Reference(ReferencePacket { answer: a, plan })
    }

    /// `base` with one field set to an edge value. `FLAG_DONE` is never set: a valid one
    /// ends the run by design.
    fn field(&mut self, base: &Packet) -> Packet {
        match *base {
            Packet::Sensor(s) => Packet::Sensor(self.sensor_field(s)),
            Packet::Control(c) => Packet::Control(self.control_field(c)),
            Packet::Reference(r) => Packet::Reference(ReferencePacket {
                answer: self.control_field(r.answer),
                plan: r.plan,
            }),
        }
    }

    fn sensor_field(&mut self, mut s: SensorPacket) -> SensorPacket {
        match self.rng.gen_range(0..14) {
            0 => s.header.plant_id = self.plant_id(),
            1 => s.header.epoch = self.u64_edge(s.header.epoch),
            2 => s.header.seq = self.u64_edge(s.header.seq),
            3 => s.header.send_time_ns = self.u64_edge(s.header.send_time_ns),
            4 => s.sample_seq = self.u64_edge(s.sample_seq),
            5 => s.sample_time_ns = self.u64_edge(s.sample_time_ns),
            6 => s.pose.x = self.f64_edge(s.pose.x),
            7 => s.pose.y = self.f64_edge(s.pose.y),
            8 => s.pose.phi = self.f64_edge(s.pose.phi),
            9 => s.applied_sample_seq = self.u64_edge(s.applied_sample_seq),
            10 => s.applied.v = self.f64_edge(s.applied.v),
            11 => s.wheel_speeds[self.rng.gen_range(0..2)] = self.f64_edge(0.0),
            12 => s.rtt_sample_seq = self.u64_edge(s.rtt_sample_seq),
            _ => s.last_rtt_s = self.f64_edge(s.last_rtt_s),
        }
        s
    }

    fn control_field(&mut self, mut c: ControlPacket) -> ControlPacket {
        match self.rng.gen_range(0..11) {
            0 => c.header.plant_id = self.plant_id(),
            1 => c.header.epoch = self.u64_edge(c.header.epoch),
            2 => c.header.seq = self.u64_edge(c.header.seq).min(self.seq_cap),
            3 => c.header.send_time_ns = self.u64_edge(c.header.send_time_ns),
            4 => c.echo_sample_seq = self.u64_edge(c.echo_sample_seq),
            5 => c.echo_sample_time_ns = self.u64_edge(c.echo_sample_time_ns),
            6 => c.cmd.v = self.f64_edge(c.cmd.v),
            7 => c.cmd.omega = self.f64_edge(c.cmd.omega),
            8 => c.ctrl_recv_ns = self.u64_edge(c.ctrl_recv_ns),
            9 => c.ctrl_send_ns = self.u64_edge(c.ctrl_send_ns),
            _ => c.flags = self.rng.gen::<u8>() & !wire::FLAG_DONE,
        }
        c
    }

    fn plant_id(&mut self) -> u32 {
        match self.rng.gen_range(0..6) {
            0 => 0,
            1 => u32::MAX,
            i => self.plant_ids[i - 2],
        }
    }

    /// An edge of a counter or a time at `v`.
    pub fn u64_edge(&mut self, v: u64) -> u64 {
        match self.rng.gen_range(0..9) {
            0 => 0,
            1 => 1,
            2 => v.wrapping_sub(1),
            3 => v,
            4 => v.wrapping_add(1),
            5 => v.wrapping_add((1 << 24) + 1),
            6 => u64::MAX,
            7 => u64::MAX / 2 + 1,
            _ => self.rng.gen(),
        }
    }

    /// An edge of a real at `v`.
    pub fn f64_edge(&mut self, v: f64) -> f64 {
        match self.rng.gen_range(0..11) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => 0.0,
            4 => -0.0,
            5 => 1e9,
            6 => -1e9,
            7 => f64::MAX,
            8 => f64::MIN_POSITIVE / 2.0,
            9 => v * 2.0,
            _ => self.rng.gen_range(-10.0..10.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::wire::vectors::{example_control, example_sensor};

    /// The same seed makes the same datagrams; every class is made; none is longer than
    /// a receiver could be handed by a socket.
    #[test]
    fn seeded_and_every_class_made() {
        let key = Arc::new(Key::new(b"0123456789abcdef0123456789abcdef").unwrap());
        for k in [None, Some(key)] {
            for base in [
                Packet::Sensor(example_sensor()),
                Packet::Control(example_control()),
            ] {
                let make = |seed| {
                    let mut m = Mutator::new(seed, k.clone(), [2, 3, 4, 5]);
                    let v: Vec<Vec<u8>> = (0..2000)
                        .map(|_| {
                            let b = m.mutant(&base, None);
                            m.remember(&b);
                            b
                        })
                        .collect();
                    (v, m.made)
                };
                let (a, made) = make(7);
                assert_eq!(a, make(7).0);
                assert_ne!(a, make(8).0);
                assert_eq!(made.len(), 9, "{made:?}");
                assert!(a.iter().all(|b| b.len() <= MAX_DATAGRAM + 64));
            }
        }
    }
}
