//! [`Recorder`]: what the cores emit (trajectory rows, datagrams, the controller's
//! decisions, the network's applied delays) turned into ROS 2 messages on the channels of
//! [`crate::topics`], encoded here and written by the [`McapSink`] thread.

use crate::live::Live;
use crate::msgs::{self, Header, PoseStamped, Time};
use crate::sink::{Crcs, McapSink, Written};
use crate::topics::{base_link, Kind, MAP};
use crate::{cdr, schema, RecordError};
use common::controller_core::Decision;
use common::plant_core::TrajectoryRow;
use common::proxy_core::DelayRecord;
use common::rtt::Dir;
use proto::auth::Key;
use proto::wire::{Packet, ReferencePacket};
use std::collections::{BTreeMap, HashMap};
use std::path::Path as FsPath;
use std::sync::Arc;

/// Spacing of the recorded path's points (m).
const PATH_STEP: f64 = 0.02;

/// How a process's clock (seconds) maps to the recording's nanoseconds: `ns = zero_ns +
/// t 1e9`. Virtual time starts at 0; a wall-clock process passes the `CLOCK_REALTIME` of
/// its clock's zero, so the files of several processes on one host share one time line.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimeBase {
    pub zero_ns: i128,
}

impl TimeBase {
    /// Virtual time: nanoseconds since the run's start.
    pub const VIRTUAL: TimeBase = TimeBase { zero_ns: 0 };

    /// The time base of a wall clock that read `t` (s) when `CLOCK_REALTIME` read
    /// `realtime_ns` (`shell::Clock::receipt`).
    pub fn realtime(t: f64, realtime_ns: i128) -> Self {
        Self {
            zero_ns: realtime_ns - (t * 1e9).round() as i128,
        }
    }

    /// The recording's nanoseconds of clock time `t` (s; 0 before the epoch).
    pub fn ns(&self, t: f64) -> u64 {
        let t = if t.is_finite() { t } else { 0.0 };
        (self.zero_ns + (t * 1e9).round() as i128).clamp(0, u64::MAX as i128) as u64
    }

    /// Seconds since the recording's epoch of clock time `t`.
    pub fn secs(&self, t: f64) -> f64 {
        self.ns(t) as f64 * 1e-9
    }
}

/// The cost so far at a row: `J1`, `J2` and `J` ([`common::cost::CostWeights::j`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostSoFar {
    pub j1: f64,
    pub j2: f64,
    pub j: f64,
}

/// What a recording holds of each plant's ground truth, by row of its trajectory (one per
/// sampling tick, as `trajectory.csv`): the pose, the twist and the TF every
/// `ground_truth_every`-th row (1: every row), `nav_msgs/Odometry` every `odom_every`-th
/// row (0: none). Row 0 is always recorded; the cost is recorded at every row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub ground_truth_every: u32,
    pub odom_every: u32,
}

impl Layout {
    /// The default: the ground truth at every tick, its odometry at every tenth.
    pub const DEFAULT: Layout = Layout {
        ground_truth_every: 1,
        odom_every: 10,
    };

    fn holds(every: u32, row: u64) -> bool {
        every != 0 && row.is_multiple_of(u64::from(every))
    }
}

impl Default for Layout {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The metadata of the odometry channel: its covariances, once for the file.
pub const ODOM_COVARIANCE: (&str, &str) = (
    "covariance",
    "zero: the pose and twist covariances of every message are 0 (ground truth, not an estimate)",
);

/// Messages written per topic, and the file's size.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordSummary {
    pub messages: BTreeMap<String, u64>,
    pub total: u64,
    pub bytes: u64,
    /// Datagrams handed to the recorder that did not decode (not recorded).
    pub undecodable: u64,
}

struct Chan {
    id: u16,
    sequence: u32,
    count: u64,
}

/// One MCAP file being recorded. Times given in seconds are on the caller's clock
/// (converted by the [`TimeBase`]).
pub struct Recorder {
    sink: Option<McapSink>,
    live: Option<Live>,
    base: TimeBase,
    key: Option<Arc<Key>>,
    schemas: HashMap<&'static str, u16>,
    channels: BTreeMap<(Kind, u32), Chan>,
    /// Rows recorded so far and the body frame, per plant.
    plants: BTreeMap<u32, (u64, String)>,
    layout: Layout,
    /// The message being encoded (its capacity kept from message to message).
    scratch: Vec<u8>,
    undecodable: u64,
    /// The last datagram decoded and what it decoded to: a virtual-time run shows each
    /// datagram more than once (sent, delivered, applied), one after the other.
    last: Option<(Vec<u8>, Packet)>,
}

fn dir_code(d: Dir) -> u8 {
    match d {
        Dir::Up => 0,
        Dir::Down => 1,
    }
}

/// 0 for a sensor packet (uplink), 1 for a command (downlink).
fn direction(p: &Packet) -> u8 {
    match p {
        Packet::Sensor(_) => 0,
        Packet::Control(_) | Packet::Reference(_) => 1,
    }
}

/// The [`msgs::Packet`] of a datagram (one end of it given) sent at `send_ns` and
/// arriving at `arrival_ns`.
pub fn packet_msg(e: &msgs::PacketEvent, send_ns: u64, arrival_ns: u64) -> msgs::Packet {
    msgs::Packet {
        direction: e.direction,
        plant_id: e.plant_id,
        seq: e.seq,
        sample_seq: e.sample_seq,
        size: e.size,
        send_time: send_ns as f64 * 1e-9,
        arrival_time: arrival_ns as f64 * 1e-9,
        delay: (arrival_ns as f64 - send_ns as f64) * 1e-9,
    }
}

/// The plant id, header sequence number and sample of a decoded datagram.
fn ids(p: &Packet) -> (u32, u64, u64, u64) {
    match p {
        Packet::Sensor(s) => (
            s.header.plant_id,
            s.header.seq,
            s.sample_seq,
            s.header.send_time_ns,
        ),
        Packet::Control(c) | Packet::Reference(ReferencePacket { answer: c, .. }) => (
            c.header.plant_id,
            c.header.seq,
            c.echo_sample_seq,
            c.header.send_time_ns,
        ),
    }
}

impl Recorder {
    /// Record into `path` (created or truncated). `key` opens authenticated datagrams.
    pub fn create(
        path: &FsPath,
        base: TimeBase,
        key: Option<Arc<Key>>,
    ) -> Result<Self, RecordError> {
        Self::new(Some(path), None, base, key)
    }

    /// [`Recorder::create`], its CRCs as `crcs` says.
    pub fn create_with(
        path: &FsPath,
        base: TimeBase,
        key: Option<Arc<Key>>,
        crcs: Crcs,
    ) -> Result<Self, RecordError> {
        let sink = McapSink::create_with(path, crcs)?;
        Ok(Self::over(Some(sink), None, base, key))
    }

    /// Record into the file `path`, stream to `live`, or both.
    pub fn new(
        path: Option<&FsPath>,
        live: Option<Live>,
        base: TimeBase,
        key: Option<Arc<Key>>,
    ) -> Result<Self, RecordError> {
        let sink = path.map(McapSink::create).transpose()?;
        Ok(Self::over(sink, live, base, key))
    }

    fn over(
        sink: Option<McapSink>,
        live: Option<Live>,
        base: TimeBase,
        key: Option<Arc<Key>>,
    ) -> Self {
        Self {
            sink,
            live,
            base,
            key,
            schemas: HashMap::new(),
            channels: BTreeMap::new(),
            plants: BTreeMap::new(),
            layout: Layout::DEFAULT,
            scratch: Vec::with_capacity(1024),
            undecodable: 0,
            last: None,
        }
    }

    /// Record the ground truth as `layout` says (before the first row).
    pub fn set_layout(&mut self, layout: Layout) {
        self.layout = layout;
    }

    pub fn time_base(&self) -> TimeBase {
        self.base
    }

    fn channel(&mut self, kind: Kind, plant_id: u32) -> Result<&mut Chan, RecordError> {
        let plant_id = if kind == Kind::Tf { 0 } else { plant_id };
        if !self.channels.contains_key(&(kind, plant_id)) {
            let schema_name = kind.topic().schema;
            let schema = match self.schemas.get(schema_name) {
                Some(&id) => id,
                None => {
                    let id = self.schemas.len() as u16 + 1;
                    if let Some(sink) = self.sink.as_mut() {
                        sink.schema(id, schema_name, schema::ros2msg(schema_name))?;
                    }
                    self.schemas.insert(schema_name, id);
                    id
                }
            };
            let id =
                u16::try_from(self.channels.len() + 1).map_err(|_| RecordError::TooManyChannels)?;
            let metadata = match kind {
                Kind::GroundTruthOdom => {
                    BTreeMap::from([(ODOM_COVARIANCE.0.into(), ODOM_COVARIANCE.1.into())])
                }
                _ => BTreeMap::new(),
            };
            if let Some(sink) = self.sink.as_mut() {
                sink.channel(id, schema, kind.name(plant_id), metadata)?;
            }
            if let Some(live) = self.live.as_mut() {
                let name = kind.name(plant_id);
                live.channel(id, &name, schema_name, schema::ros2msg(schema_name))?;
            }
            self.channels.insert(
                (kind, plant_id),
                Chan {
                    id,
                    sequence: 0,
                    count: 0,
                },
            );
        }
        Ok(self
            .channels
            .get_mut(&(kind, plant_id))
            .unwrap_or_else(|| unreachable!("inserted above")))
    }

    /// Write an encoded message on `kind`'s channel of `plant_id` (nanosecond times).
    pub fn raw(
        &mut self,
        kind: Kind,
        plant_id: u32,
        log_ns: u64,
        publish_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let c = self.channel(kind, plant_id)?;
        c.sequence = c.sequence.wrapping_add(1);
        c.count += 1;
        let (id, seq) = (c.id, c.sequence);
        if let Some(live) = &self.live {
            live.log(id, log_ns, data);
        }
        match self.sink.as_mut() {
            Some(sink) => sink.message(id, seq, log_ns, publish_ns, data),
            None => Ok(()),
        }
    }

    fn put<T: serde::Serialize>(
        &mut self,
        kind: Kind,
        plant_id: u32,
        log_ns: u64,
        publish_ns: u64,
        msg: &T,
    ) -> Result<(), RecordError> {
        let mut buf = std::mem::take(&mut self.scratch);
        let r = cdr::encode_into(&mut buf, msg)
            .and_then(|()| self.raw(kind, plant_id, log_ns, publish_ns, &buf));
        self.scratch = buf;
        r
    }

    fn header(ns: u64, frame: &str) -> Header {
        Header {
            stamp: Time::from_ns(ns),
            frame_id: frame.to_string(),
        }
    }

    /// The scenario the run ran: metadata `scenario` (key `toml`) and the attachment
    /// `scenario.toml`.
    pub fn scenario(&mut self, toml: &str) -> Result<(), RecordError> {
        let Some(sink) = self.sink.as_mut() else {
            return Ok(());
        };
        let map = BTreeMap::from([("toml".to_string(), toml.to_string())]);
        sink.metadata("scenario", map)?;
        sink.attachment(
            "scenario.toml",
            "application/toml",
            0,
            toml.as_bytes().to_vec(),
        )
    }

    /// The reference path of `plant_id`, at clock time `t`.
    pub fn path(
        &mut self,
        plant_id: u32,
        t: f64,
        path: &common::path::Path,
    ) -> Result<(), RecordError> {
        let ns = self.base.ns(t);
        let n = (path.length() / PATH_STEP).ceil().max(1.0) as usize;
        let poses = (0..=n)
            .map(|i| {
                let d = (i as f64 * PATH_STEP).min(path.length());
                let [x, y] = path.point(d);
                PoseStamped {
                    header: Self::header(ns, MAP),
                    pose: msgs::Pose::planar(proto::geom::Pose {
                        x,
                        y,
                        phi: path.heading(d),
                    }),
                }
            })
            .collect();
        let msg = msgs::NavPath {
            header: Self::header(ns, MAP),
            poses,
        };
        self.put(Kind::Path, plant_id, ns, ns, &msg)
    }

    /// A ground-truth row of `plant_id` with the cost so far: its pose, twist, TF and
    /// odometry as the [`Layout`] says, and its cost.
    pub fn row(
        &mut self,
        plant_id: u32,
        row: &TrajectoryRow,
        cost: CostSoFar,
    ) -> Result<(), RecordError> {
        let ns = self.base.ns(row.t);
        let (k, frame) = {
            let (k, frame) = self
                .plants
                .entry(plant_id)
                .or_insert_with(|| (0, base_link(plant_id)));
            *k += 1;
            (*k - 1, frame.clone())
        };
        let pose = msgs::Pose::planar(row.pose);
        let twist = msgs::Twist::unicycle(row.vel);
        if Layout::holds(self.layout.ground_truth_every, k) {
            self.put(
                Kind::GroundTruthPose,
                plant_id,
                ns,
                ns,
                &PoseStamped {
                    header: Self::header(ns, MAP),
                    pose,
                },
            )?;
            self.put(
                Kind::GroundTruthTwist,
                plant_id,
                ns,
                ns,
                &msgs::TwistStamped {
                    header: Self::header(ns, &frame),
                    twist,
                },
            )?;
            let tf = msgs::TfMessage {
                transforms: vec![msgs::TransformStamped {
                    header: Self::header(ns, MAP),
                    child_frame_id: frame.clone(),
                    transform: msgs::Transform::of_pose(pose),
                }],
            };
            self.put(Kind::Tf, plant_id, ns, ns, &tf)?;
        }
        if Layout::holds(self.layout.odom_every, k) {
            let odom = msgs::Odometry {
                header: Self::header(ns, MAP),
                child_frame_id: frame,
                pose: msgs::PoseWithCovariance {
                    pose,
                    ..Default::default()
                },
                twist: msgs::TwistWithCovariance {
                    twist,
                    ..Default::default()
                },
            };
            self.put(Kind::GroundTruthOdom, plant_id, ns, ns, &odom)?;
        }
        let c = msgs::Cost {
            plant_id,
            dist: row.dist,
            j1: cost.j1,
            j2: cost.j2,
            j: cost.j,
        };
        self.put(Kind::Cost, plant_id, ns, ns, &c)
    }

    fn decode(&mut self, bytes: &[u8]) -> Option<Packet> {
        if let Some((b, p)) = &self.last {
            if b.as_slice() == bytes {
                return Some(*p);
            }
        }
        let Ok(p) = proto::auth::decode(self.key.as_deref(), bytes) else {
            self.undecodable += 1;
            return None;
        };
        let (b, last) = self.last.get_or_insert_with(|| (Vec::new(), p));
        b.clear();
        b.extend_from_slice(bytes);
        *last = p;
        Some(p)
    }

    /// A datagram this process sent at clock time `t`: a sensor packet also gives the
    /// measured pose. With `events`, its [`Kind::PacketEvents`] message too.
    pub fn sent(&mut self, t: f64, bytes: &[u8], events: bool) -> Result<(), RecordError> {
        let Some(p) = self.decode(bytes) else {
            return Ok(());
        };
        let ns = self.base.ns(t);
        if let Packet::Sensor(s) = &p {
            let stamp = self.base.ns(s.sample_time_ns as f64 * 1e-9);
            let msg = PoseStamped {
                header: Self::header(stamp, MAP),
                pose: msgs::Pose::planar(s.pose),
            };
            self.put(Kind::MeasuredPose, s.header.plant_id, ns, stamp, &msg)?;
        }
        if events {
            self.event(&p, 0, ns, bytes.len())?;
        }
        Ok(())
    }

    /// A datagram this process received at clock time `t` ([`Kind::PacketEvents`]).
    pub fn received(&mut self, t: f64, bytes: &[u8]) -> Result<(), RecordError> {
        let Some(p) = self.decode(bytes) else {
            return Ok(());
        };
        let ns = self.base.ns(t);
        self.event(&p, 1, ns, bytes.len())
    }

    fn event(&mut self, p: &Packet, event: u8, ns: u64, size: usize) -> Result<(), RecordError> {
        let (plant_id, seq, sample_seq, _) = ids(p);
        let msg = msgs::PacketEvent {
            direction: direction(p),
            event,
            plant_id,
            seq,
            sample_seq,
            size: size as u32,
            stamp_ns: ns,
        };
        self.put(Kind::PacketEvents, plant_id, ns, ns, &msg)
    }

    /// A datagram delivered at clock time `t`, sent at its header's send time (on the same
    /// clock: virtual time) ([`Kind::Packets`]).
    pub fn delivered(&mut self, t: f64, bytes: &[u8]) -> Result<(), RecordError> {
        let Some(p) = self.decode(bytes) else {
            return Ok(());
        };
        let (_, _, _, send_ns) = ids(&p);
        let send = self.base.ns(send_ns as f64 * 1e-9);
        self.packet(&p, send, self.base.ns(t), bytes.len())
    }

    /// A datagram sent at `send_ns` and arriving at `arrival_ns` ([`Kind::Packets`]).
    pub fn packet(
        &mut self,
        p: &Packet,
        send_ns: u64,
        arrival_ns: u64,
        size: usize,
    ) -> Result<(), RecordError> {
        let (plant_id, seq, sample_seq, _) = ids(p);
        let end = msgs::PacketEvent {
            direction: direction(p),
            event: 1,
            plant_id,
            seq,
            sample_seq,
            size: size as u32,
            stamp_ns: arrival_ns,
        };
        let msg = packet_msg(&end, send_ns, arrival_ns);
        self.put(Kind::Packets, plant_id, arrival_ns, send_ns, &msg)
    }

    /// A command the plant applied at clock time `t` (the datagram it came in), which
    /// closed an RTT of `rtt` s.
    pub fn applied(&mut self, t: f64, bytes: &[u8], rtt: f64) -> Result<(), RecordError> {
        let Some(p) = self.decode(bytes) else {
            return Ok(());
        };
        let Some(c) = p.answer() else {
            return Ok(());
        };
        let ns = self.base.ns(t);
        let sample = self.base.ns(c.echo_sample_time_ns as f64 * 1e-9);
        let id = c.header.plant_id;
        let msg = msgs::AppliedCommand {
            plant_id: id,
            sample_seq: c.echo_sample_seq,
            sample_time: sample as f64 * 1e-9,
            v: c.cmd.v,
            omega: c.cmd.omega,
            rtt,
        };
        self.put(Kind::AppliedCommand, id, ns, ns, &msg)?;
        let twist = msgs::TwistStamped {
            header: Self::header(sample, &base_link(id)),
            twist: msgs::Twist::unicycle(c.cmd),
        };
        self.put(Kind::CommandTwist, id, ns, ns, &twist)
    }

    /// The controller's decision for a sample, at clock time `t`: the GSM's state and its
    /// predicted pose.
    pub fn decision(&mut self, t: f64, d: &Decision) -> Result<(), RecordError> {
        let ns = self.base.ns(t);
        let msg = msgs::GsmState {
            plant_id: d.plant_id,
            sample_seq: d.sample_seq,
            tau_hat: d.tau_hat,
            predicted_x: d.predicted.x,
            predicted_y: d.predicted.y,
            predicted_phi: d.predicted.phi,
            curvature: d.curvature,
            k_new: d.k_new,
            tracker_v: d.tracker_cmd.v,
            tracker_omega: d.tracker_cmd.omega,
            v: d.cmd.v,
            omega: d.cmd.omega,
            done: d.done,
        };
        self.put(Kind::Gsm, d.plant_id, ns, ns, &msg)?;
        let pose = PoseStamped {
            header: Self::header(ns, MAP),
            pose: msgs::Pose::planar(d.predicted),
        };
        self.put(Kind::PredictedPose, d.plant_id, ns, ns, &pose)
    }

    /// A delay the network applied to a datagram of `plant_id`.
    pub fn delay(&mut self, plant_id: u32, r: &DelayRecord) -> Result<(), RecordError> {
        let ns = self.base.ns(r.t);
        let msg = msgs::AppliedDelay {
            direction: dir_code(r.dir),
            flow: r.flow,
            delay: r.delay,
            rtt: r.rtt,
        };
        self.put(Kind::AppliedDelay, plant_id, ns, ns, &msg)
    }

    /// Messages written so far per topic.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let mut m = BTreeMap::new();
        for ((kind, id), c) in &self.channels {
            *m.entry(kind.name(*id)).or_insert(0) += c.count;
        }
        m
    }

    /// Write the file's summary and close it.
    pub fn finish(self) -> Result<RecordSummary, RecordError> {
        let messages = self.counts();
        let undecodable = self.undecodable;
        let Written {
            messages: total,
            bytes,
        } = match self.sink {
            Some(sink) => sink.finish()?,
            None => Written::default(),
        };
        Ok(RecordSummary {
            messages,
            total,
            bytes,
            undecodable,
        })
    }
}
