//! Deliberately broken protocol peers, for showing that `ispace conformance` catches what
//! it claims to: each runs on a thread over a loopback socket until dropped.
//!
//! * [`BrokenController`]: a UDP echo, or a controller that answers every fresh sample
//!   but ignores epochs, accepts any tag, does not echo the sample it answers, sends
//!   plans that are over before they arrive, or amplifies.
//! * [`NaivePlant`]: a plant that sends a sample every period whatever happens, stamps no
//!   send time, reports no RTT, and applies any datagram that looks like a command
//!   (reading fields at their offsets, checking nothing: no tag, no epoch, no echo).

use proto::auth::{self, Key, TAG_LEN};
use proto::geom::{Command, Pose};
use proto::wire::{
    self, ControlPacket, Header, Packet, Plan, ReferencePacket, ReferencePoint, SensorPacket,
    PROTOCOL_VERSION,
};
use std::collections::HashMap;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What is wrong with a [`BrokenController`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flaw {
    /// Sends every datagram back as it came.
    Echo,
    /// One session per plant id, whatever the epoch (a new epoch's samples look stale).
    IgnoresEpochs,
    /// With a key, strips the tag without checking it.
    AcceptsBadTag,
    /// Answers with its own counter and time 0 instead of the sample's number and time.
    NoEcho,
    /// Answers with reference packets (§19) whose plan is one point due at the sample's
    /// instant: over before the answer can reach the plant.
    ShortPlan,
    /// Answers every sample, validated or not, with a reference packet of the most points
    /// (§19): ten times the bytes of the sample, a reflection amplifier (§12.3).
    Amplifies,
}

/// A peer thread and its address; stopped and joined when dropped.
pub struct Peer {
    pub addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for Peer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn spawn(socket: UdpSocket, mut step: impl FnMut(&UdpSocket) + Send + 'static) -> Peer {
    let addr = socket.local_addr().expect("local address");
    socket
        .set_read_timeout(Some(Duration::from_millis(5)))
        .expect("read timeout");
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::spawn(move || {
        while !flag.load(Ordering::Relaxed) {
            step(&socket);
        }
    });
    Peer {
        addr,
        stop,
        thread: Some(thread),
    }
}

fn seal_if(key: Option<&Key>, p: &Packet) -> Vec<u8> {
    let mut b = Vec::new();
    wire::encode(p, &mut b);
    if let Some(k) = key {
        auth::seal(k, &mut b);
    }
    b
}

/// A broken controller on a loopback port.
pub struct BrokenController;

impl BrokenController {
    pub fn start(flaw: Flaw, key: Option<Key>) -> Peer {
        let socket = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let origin = Instant::now();
        // Session: last sample number answered, by (plant id, epoch or 0).
        let mut last: HashMap<(u32, u64), u64> = HashMap::new();
        let mut seq = 0u64;
        let mut buf = [0u8; 2048];
        spawn(socket, move |s| {
            let Ok((n, from)) = s.recv_from(&mut buf) else {
                return;
            };
            let bytes = &buf[..n];
            if flaw == Flaw::Echo {
                let _ = s.send_to(bytes, from);
                return;
            }
            let decoded = match (&key, flaw) {
                (Some(_), Flaw::AcceptsBadTag) if n > TAG_LEN => {
                    let mut plain = bytes[..n - TAG_LEN].to_vec();
                    plain[4] = PROTOCOL_VERSION;
                    wire::decode(&plain)
                }
                _ => auth::decode(key.as_ref(), bytes),
            };
            let Ok(Packet::Sensor(p)) = decoded else {
                return;
            };
            let epoch = if flaw == Flaw::IgnoresEpochs {
                0
            } else {
                p.header.epoch
            };
            let top = last.entry((p.header.plant_id, epoch)).or_insert(0);
            if p.sample_seq <= *top {
                return;
            }
            *top = p.sample_seq;
            seq += 1;
            let t2 = origin.elapsed().as_nanos() as u64;
            let (echo, echo_time) = match flaw {
                Flaw::NoEcho => (seq, 0),
                _ => (p.sample_seq, p.sample_time_ns),
            };
            let mut reply = ControlPacket {
                header: Header {
                    plant_id: p.header.plant_id,
                    epoch: p.header.epoch,
                    seq,
                    send_time_ns: t2,
                },
                echo_sample_seq: echo,
                echo_sample_time_ns: echo_time,
                cmd: Command::new(0.1, 0.0),
                ctrl_recv_ns: t2,
                ctrl_send_ns: t2,
                flags: 0,
            };
            let t3 = origin.elapsed().as_nanos() as u64 + 1;
            reply.ctrl_send_ns = t3;
            reply.header.send_time_ns = t3;
            let answer = if matches!(flaw, Flaw::ShortPlan | Flaw::Amplifies) {
                let mut plan = Plan::new(0, 10_000_000);
                let points = if flaw == Flaw::Amplifies {
                    wire::MAX_REFERENCE_POINTS
                } else {
                    1
                };
                for _ in 0..points {
                    plan.push(ReferencePoint::new(p.pose, reply.cmd));
                }
                Packet::Reference(ReferencePacket {
                    answer: reply,
                    plan,
                })
            } else {
                Packet::Control(reply)
            };
            let _ = s.send_to(&seal_if(key.as_ref(), &answer), from);
        })
    }
}

/// What is wrong with a [`BrokenPlant`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantFlaw {
    /// Sends a sample every 10 ms whatever happens, stamps no send time, reports no RTT,
    /// and applies anything that looks like a command (fields read at their offsets,
    /// nothing checked: no tag, epoch, plant id, echo, staleness or bounds).
    Naive,
    /// Every 100 ms; numbers samples from 2, and only when a command arrives (so a resend
    /// repeats the number), one header `seq` for every packet, a first sample that claims a
    /// command, an off-by-one `applied_sample_seq`, and a thread that dies on a datagram
    /// shorter than a header.
    Sloppy,
}

/// A broken plant sending to `controller`.
pub struct BrokenPlant;

impl BrokenPlant {
    pub fn start(flaw: PlantFlaw, controller: SocketAddr, key: Option<Key>) -> Peer {
        let socket = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let origin = Instant::now();
        let epoch = 1_000 + u64::from(std::process::id());
        let period = match flaw {
            PlantFlaw::Naive => Duration::from_millis(10),
            PlantFlaw::Sloppy => Duration::from_millis(100),
        };
        let mut sample = match flaw {
            PlantFlaw::Naive => 1u64,
            PlantFlaw::Sloppy => 2,
        };
        let mut sent = 0u64;
        let mut applied = match flaw {
            PlantFlaw::Naive => (0u64, Command::STOP),
            PlantFlaw::Sloppy => (1u64, Command::STOP),
        };
        let mut dead = false;
        let mut next = Instant::now();
        let mut buf = [0u8; 2048];
        spawn(socket, move |s| {
            if dead {
                std::thread::sleep(Duration::from_millis(5));
                return;
            }
            if Instant::now() >= next {
                next += period;
                sent += 1;
                let t = origin.elapsed().as_nanos() as u64;
                let p = SensorPacket {
                    header: Header {
                        plant_id: 1,
                        epoch,
                        seq: if flaw == PlantFlaw::Sloppy { 7 } else { sent },
                        send_time_ns: t,
                    },
                    sample_seq: if flaw == PlantFlaw::Sloppy {
                        sample
                    } else {
                        sent
                    },
                    sample_time_ns: t,
                    pose: Pose::new(0.0, 0.0, 0.0),
                    applied_sample_seq: applied.0,
                    applied: applied.1,
                    wheel_speeds: [0.0, 0.0],
                    rtt_sample_seq: 0,
                    last_rtt_s: 0.0,
                };
                let _ = s.send_to(&seal_if(key.as_ref(), &Packet::Sensor(p)), controller);
            }
            let _ = s.set_read_timeout(Some(Duration::from_millis(1)));
            let Ok((n, _)) = s.recv_from(&mut buf) else {
                return;
            };
            if flaw == PlantFlaw::Sloppy && n < wire::HEADER_LEN {
                dead = true;
                return;
            }
            // Fields at their offsets, nothing checked.
            let f = |at: usize| {
                let b: [u8; 8] = buf[at..at + 8].try_into().unwrap_or([0; 8]);
                b
            };
            if n >= 66 {
                let echo = u64::from_le_bytes(f(34));
                let cmd = Command::new(f64::from_le_bytes(f(50)), f64::from_le_bytes(f(58)));
                applied = match flaw {
                    PlantFlaw::Naive => (echo, cmd),
                    PlantFlaw::Sloppy => (echo + 1, cmd),
                };
                sample += 1;
            }
        })
    }
}
