//! The controller's core: one session per plant, each running its middleware (the GSM by
//! default; `crate::middleware`) in front of an unmodified path tracker.
//!
//! No I/O and no clock: `now` is seconds on the controller's clock. Call order:
//! `handle_datagram(now, from, bytes)` for each datagram, then drain `poll_transmit()`
//! (replies to send, with their destination); call `handle_timeout(now)` whenever
//! `now >= poll_timeout()` to evict idle sessions. A caller that measures its handling
//! time bills each decision with `charge(seconds)` after `handle_datagram` (the session's
//! budget, [`Limits`]); one that does not (the simulator) never throttles a session.
//!
//! Per sensor packet (`docs/PROTOCOL.md`, `docs/GSM.md`): the middleware takes the RTT the
//! plant measured (each measurement once) and the sample, and gives the pose the tracker
//! runs on (the GSM's FP: the pose predicted for the instant the command will land); the
//! middleware then shapes the tracker's command (the GSM's GS: its speed for `tau_hat`),
//! and the reply echoes the sample's sequence number and time with the controller's receive
//! and send times (both `now` here; the I/O layer writes the real send instant as the
//! datagram leaves, [`proto::auth::stamp_send`], so `ctrl_send_ns - ctrl_recv_ns` is the
//! controller's own time). Without a key a plant is identified by its source address and plant
//! id, and a new epoch from the same plant resets its session. With a key a session is the
//! plant id's, its replay window the (plant id, epoch)'s, and no session is opened, reset or
//! moved to a new address before the sender shows a cookie for that address
//! (`docs/PROTOCOL.md` §20, [`proto::cookie`]). Duplicated or older samples are dropped as
//! stale.

use crate::gsm::GsmConfig;
use crate::middleware::{Middleware, MiddlewareSpec, Sample};
use crate::path::Path;
use crate::reservoir::Reservoir;
use crate::tracker::{
    PpParams, PurePursuit, QcParams, QuadraticCurve, Tracker, VectorPursuit, VpParams,
};
use crate::ugv::DiffDrive;
use proto::drops::DropCounters;
use proto::geom::{Command, Pose};
use proto::wire::secs_to_ns;
use proto::wire::{
    self, ControlPacket, Header, Packet, Plan, ReferencePacket, SensorPacket, FLAG_DONE,
};
use std::collections::{HashMap, VecDeque};
use std::hash::Hash;
use std::sync::Arc;

mod amplification;
pub use amplification::{AddressValidation, AMPLIFICATION_LIMIT};
mod limits;
pub use crate::rate::SOURCES_TRACKED;
pub use limits::Limits;

/// Largest RTT (s) a sample's report is taken at: the plant's RTO ceiling
/// (`docs/PROTOCOL.md` §11.2). A longer report (§8.3 lets through up to 3,600 s) is taken
/// as this, so no horizon a middleware derives from the RTT, and no work it does per
/// sample, grows with what a datagram claims.
pub const RTT_CEILING: f64 = 1.0;

/// Largest forward jump of `sample_seq` within a session.
pub const MAX_SAMPLE_SEQ_JUMP: u64 = 1 << 24;

/// Which tracker each session runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackerKind {
    Qc(QcParams),
    Pp(PpParams),
    Vp(VpParams),
}

impl TrackerKind {
    /// A fresh tracker of this kind.
    pub fn build(&self) -> Box<dyn Tracker> {
        match *self {
            TrackerKind::Qc(p) => Box::new(QuadraticCurve::new(p)),
            TrackerKind::Pp(p) => Box::new(PurePursuit::new(p)),
            TrackerKind::Vp(p) => Box::new(VectorPursuit::new(p)),
        }
    }
}

/// Controller configuration.
#[derive(Debug, Clone)]
pub struct ControllerConfig {
    pub path: Arc<Path>,
    pub tracker: TrackerKind,
    /// The GSM's settings, which the other middlewares share where they need them.
    pub gsm: GsmConfig,
    /// Which middleware each session runs.
    pub middleware: MiddlewareSpec,
    /// The robot's kinematics, to turn reported wheel speeds into `(v, omega)`.
    pub drive: DiffDrive,
    /// Arrival radius (m) on the measured pose; then the reply is STOP with `FLAG_DONE`.
    pub goal_radius: f64,
    /// Most sessions held at once; new plants beyond it are dropped (`session_table_full`)
    /// unless an idle session can be evicted.
    pub max_sessions: usize,
    /// A session unheard-of for this long is evicted (s).
    pub session_idle: f64,
    /// What one session and one source may take ([`Limits`]).
    pub limits: Limits,
}

/// Counters kept by the controller core.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct ControllerCounters {
    pub received: u64,
    pub replies: u64,
    /// Replies that carried a plan (reference packets, `stream`), and their points.
    pub plans: u64,
    pub plan_points: u64,
    /// Replies sent without their plan to an unvalidated address (over its budget,
    /// [`AddressValidation`]); a reply withheld whole is the drop `unvalidated_address`.
    pub plans_withheld: u64,
    pub sessions_opened: u64,
    pub epoch_resets: u64,
    pub sessions_evicted: u64,
    /// Unkeyed: sessions closed to make room, in a full table, for a plant of a source
    /// holding fewer sessions than the source holding the most.
    pub sessions_displaced: u64,
    /// Keyed: cookie replies sent (a sample that would open a session, start an epoch or
    /// move a session, from an address not yet shown live; `proto::cookie`), and sessions
    /// moved to a validated new address.
    pub cookie_replies: u64,
    pub migrations: u64,
    pub drops: DropCounters,
}

struct Session<A> {
    /// Where replies go (keyed: the last address validated for the session).
    addr: A,
    epoch: u64,
    last_sample_seq: u64,
    last_rtt_seq: u64,
    last_seen: f64,
    tx_seq: u64,
    window: proto::auth::ReplayWindow,
    tracker: Box<dyn Tracker>,
    middleware: Box<dyn Middleware>,
    /// The predictions not yet checked, oldest first: sample seq, sample instant (s),
    /// pose (one in the stop-and-wait loop, one per sample of a round trip in the
    /// periodic loop; at most [`PREDICTIONS_PENDING`]).
    predictions: VecDeque<(u64, f64, Pose)>,
    validation: AddressValidation,
    /// Handling time left to spend (s; [`Limits::cpu_budget`]).
    budget: crate::rate::Bucket,
}

/// Predictions of a session awaiting their landing.
pub const PREDICTIONS_PENDING: usize = 1024;

/// Prediction errors kept per controller for the median ([`ControllerCore::prediction_errors`]).
pub const PREDICTION_ERRORS_KEPT: usize = 10_000;

/// What the controller did with the last sample of a session (for logs and tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub plant_id: u32,
    pub sample_seq: u64,
    pub measured: Pose,
    pub predicted: Pose,
    pub tau_hat: f64,
    /// The tracker's curvature (1/m) and the GS's `K_new` there at `tau_hat` (m/s; NaN
    /// with GS off).
    pub curvature: f64,
    pub k_new: f64,
    pub tracker_cmd: Command,
    pub cmd: Command,
    pub done: bool,
    /// The previous prediction's error (m): the distance from the pose predicted for that
    /// command's landing to the pose at its landing (this sample's pose, carried back over
    /// the few ms between landing and sample with the measured velocity). `None` when the
    /// middleware does not predict or this sample does not close a prediction.
    pub prediction_error: Option<f64>,
    /// The plan the reply carried (`stream`): its points and its last point's time after
    /// the sample (s); `(0, 0.0)` for a plain command.
    pub plan_points: usize,
    pub plan_span: f64,
}

/// The controller state machine, generic over the peer address type.
pub struct ControllerCore<A> {
    cfg: ControllerConfig,
    /// Keyed by plant id alone with a key (`None` address), else by address and plant id.
    sessions: HashMap<(Option<A>, u32), Session<A>>,
    /// Keyed: the highest epoch of a validated session per plant id, kept after eviction
    /// (at most [`EPOCHS_KEPT`] plant ids).
    epochs: HashMap<u32, u64>,
    cookie_secret: Option<proto::cookie::CookieSecret>,
    /// The last datagram belonged to a session that exists ([`Self::last_in_session`]).
    last_in_session: bool,
    /// Unkeyed: the sessions (address, plant id) of each source ([`Self::set_source_of`]),
    /// the source holding the most (within one), and when idle sessions may next be looked
    /// for.
    by_source: HashMap<A, Vec<(A, u32)>>,
    source_of: fn(&A) -> A,
    /// Datagrams outside a session, per source ([`Limits::source_rate`]).
    source_rate: crate::rate::SourceRate<A>,
    /// The session of the last sample decided, until [`Self::charge`] bills it.
    to_charge: Option<(Option<A>, u32)>,
    fattest: Option<A>,
    next_idle_scan: f64,
    counters: ControllerCounters,
    tx: VecDeque<(A, Vec<u8>)>,
    /// The decision of the last datagram handled whose reply was queued, until
    /// [`Self::poll_decision`] takes it.
    decided: Option<Decision>,
    /// With a key: packets sealed/opened, a replay window per session, epochs only rise.
    key: Option<Arc<proto::auth::Key>>,
    /// First header `seq` of a new session's replies, minus one (see [`Self::set_seq_base`]).
    seq_base: u64,
    prediction_errors: Reservoir,
}

impl<A: Clone + Eq + Hash> ControllerCore<A> {
    pub fn new(cfg: ControllerConfig) -> Self {
        // The gain table, built once for every session.
        let gsm = cfg.gsm.clone().prepared();
        let cfg = ControllerConfig { gsm, ..cfg };
        Self {
            cfg,
            sessions: HashMap::new(),
            epochs: HashMap::new(),
            cookie_secret: None,
            last_in_session: false,
            by_source: HashMap::new(),
            source_of: A::clone,
            source_rate: crate::rate::SourceRate::new(),
            to_charge: None,
            fattest: None,
            next_idle_scan: 0.0,
            counters: ControllerCounters::default(),
            tx: VecDeque::new(),
            decided: None,
            key: None,
            seq_base: 0,
            prediction_errors: Reservoir::new(PREDICTION_ERRORS_KEPT),
        }
    }

    /// The prediction errors (m) of every session so far ([`Decision::prediction_error`]).
    pub fn prediction_errors(&self) -> &Reservoir {
        &self.prediction_errors
    }

    /// Authenticate every packet with `key` (see [`proto::auth`]). Sensor packets then pass
    /// a per-session replay window, and a session accepts only a higher epoch than its own.
    /// A session is then keyed by its plant id, its replay window by (plant id, epoch), and
    /// no session is opened, reset to a new epoch or moved to a new address before the
    /// sender shows a cookie for that address (`proto::cookie`; the secret is derived from
    /// the key unless [`Self::set_cookie_secret`] gives one).
    pub fn set_key(&mut self, key: Arc<proto::auth::Key>) {
        if self.cookie_secret.is_none() {
            self.cookie_secret = Some(proto::cookie::CookieSecret::derived(&key));
        }
        self.key = Some(key);
    }

    /// The secret cookies are made with (the binary draws one at random at start, so a
    /// restarted controller honours none of its predecessor's cookies).
    pub fn set_cookie_secret(&mut self, secret: proto::cookie::CookieSecret) {
        self.cookie_secret = Some(secret);
    }

    /// Map an address to its source, the unit of [`Limits::max_sessions_per_source`],
    /// [`Limits::source_rate`] and of the displacement in a full table (default: every
    /// address is a source of its own; the binary: its IP address, an IPv6 /64,
    /// [`source_of_socket`]).
    pub fn set_source_of(&mut self, source_of: fn(&A) -> A) {
        self.source_of = source_of;
    }

    /// Bill `seconds` of handling (measured by the caller, e.g. from taking the datagram
    /// to its reply) to the session of the last sample decided since the last call, if
    /// any ([`Limits::cpu_budget`]).
    pub fn charge(&mut self, seconds: f64) {
        if let Some(key) = self.to_charge.take() {
            if let Some(s) = self.sessions.get_mut(&key) {
                s.budget.spend(seconds.max(0.0));
            }
        }
    }

    /// Whether the last datagram handled belonged to a session that exists now (what a
    /// recording may open a channel for).
    pub fn last_in_session(&self) -> bool {
        self.last_in_session
    }

    /// Number replies of new sessions from `base + 1` (default 0). A restarted controller
    /// passes e.g. its start time in ns, so its replies are not taken for replays of its
    /// predecessor's by a plant's replay window.
    pub fn set_seq_base(&mut self, base: u64) {
        self.seq_base = base.min(proto::wire::bounds::MAX_SEQ / 2);
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn counters(&self) -> &ControllerCounters {
        &self.counters
    }

    pub fn sessions(&self) -> usize {
        self.sessions.len()
    }

    /// The decision the last [`Self::handle_datagram`] replied with (its reply is queued
    /// for [`Self::poll_transmit`]), once; `None` when that datagram was not answered with
    /// a decision (dropped, a cookie reply, the answer withheld).
    pub fn poll_decision(&mut self) -> Option<Decision> {
        self.decided.take()
    }

    /// A reply to send, with its destination.
    pub fn poll_transmit(&mut self) -> Option<(A, Vec<u8>)> {
        self.tx.pop_front()
    }

    /// Next instant `handle_timeout` wants to run (idle eviction).
    pub fn poll_timeout(&self) -> Option<f64> {
        self.sessions
            .values()
            .map(|s| s.last_seen + self.cfg.session_idle)
            .min_by(|a, b| a.total_cmp(b))
    }

    /// Evict sessions idle since before `now - session_idle`.
    pub fn handle_timeout(&mut self, now: f64) {
        let idle = self.cfg.session_idle;
        let before = self.sessions.len();
        let mut gone = Vec::new();
        self.sessions.retain(|k, s| {
            let keep = now - s.last_seen < idle;
            if !keep {
                gone.push(k.clone());
            }
            keep
        });
        for (addr, pid) in gone {
            if let Some(a) = addr {
                self.forget_source(&a, pid);
            }
        }
        self.counters.sessions_evicted += (before - self.sessions.len()) as u64;
    }

    fn forget_source(&mut self, a: &A, pid: u32) {
        let src = (self.source_of)(a);
        if let Some(v) = self.by_source.get_mut(&src) {
            v.retain(|(x, p)| !(*p == pid && x == a));
            if v.is_empty() {
                self.by_source.remove(&src);
                if self.fattest.as_ref() == Some(&src) {
                    self.fattest = None;
                }
            }
        }
    }

    /// Unkeyed, the table full of live sessions: close the newest session of the source
    /// holding the most, if `from` holds fewer than it less one (the fattest flow loses,
    /// as in fq_codel, RFC 8290). So one source's many plant ids cannot keep out another
    /// source's plant, and never close a session of a source holding fewer.
    fn displace_for(&mut self, from: &A) -> bool {
        let from = &(self.source_of)(from);
        if self.fattest.is_none() {
            self.fattest = self
                .by_source
                .iter()
                .max_by_key(|(_, v)| v.len())
                .map(|(a, _)| a.clone());
        }
        let Some(fat) = self.fattest.clone() else {
            return false;
        };
        let mine = self.by_source.get(from).map_or(0, Vec::len);
        let theirs = self.by_source.get(&fat).map_or(0, Vec::len);
        if fat == *from || mine + 1 >= theirs {
            return false;
        }
        let Some((addr, pid)) = self.by_source.get_mut(&fat).and_then(Vec::pop) else {
            return false;
        };
        if theirs == 1 {
            self.by_source.remove(&fat);
            self.fattest = None;
        }
        self.sessions.remove(&(Some(addr), pid));
        self.counters.sessions_displaced += 1;
        true
    }

    /// A datagram from `from` arrived at `now`.
    pub fn handle_datagram(&mut self, now: f64, from: A, bytes: &[u8]) {
        self.counters.received += 1;
        self.last_in_session = false;
        self.to_charge = None;
        self.decided = None;
        let (sensor, cookie) = match proto::auth::decode_with_cookie(self.key.as_deref(), bytes) {
            Ok((Packet::Sensor(s), cookie)) => (s, cookie),
            Ok((Packet::Control(_) | Packet::Reference(_), _)) => {
                return self.counters.drops.count("wrong_kind")
            }
            Err(e) => return self.counters.drops.count(e.reason()),
        };
        let admitted = match self.key.is_some() {
            true => self.admit_keyed(now, &from, &sensor, cookie.as_ref()),
            false => self.admit_plain(now, &from, &sensor),
        };
        let key = match admitted {
            Ok(key) => key,
            Err(Some(reason)) => return self.counters.drops.count(reason),
            Err(None) => return,
        };
        let Some(session) = self.sessions.get_mut(&key) else {
            return;
        };
        self.last_in_session = true;
        let keyed = self.key.is_some();
        let limits = &self.cfg.limits;
        if let Err(reason) = take_sample(keyed, limits, session, &sensor, bytes.len(), now) {
            return self.counters.drops.count(reason);
        }
        // Only a sample the session takes keeps it alive: replays and stale copies do not.
        session.last_seen = now;
        session.last_sample_seq = sensor.sample_seq;
        let (decision, plan) = decide(&self.cfg, session, &sensor, now);
        self.to_charge = Some(key);
        if let Some(e) = decision.prediction_error {
            self.prediction_errors.push(e);
        }
        session.tx_seq += 1;
        let answer = answer_to(&sensor, &decision, session.tx_seq, secs_to_ns(now));
        let key = self.key.as_deref();
        match reply_bytes(key, &session.validation, &mut self.counters, answer, plan) {
            Some(buf) => {
                session.validation.on_sent(buf.len(), sensor.sample_seq);
                self.tx.push_back((session.addr.clone(), buf));
                self.counters.replies += 1;
                self.decided = Some(decision);
            }
            None => self.counters.drops.count("unvalidated_address"),
        }
    }

    /// Unkeyed: the session of `(from, plant id)`, opened or reset to a new epoch as needed.
    #[allow(clippy::type_complexity)]
    fn admit_plain(
        &mut self,
        now: f64,
        from: &A,
        sensor: &SensorPacket,
    ) -> Result<(Option<A>, u32), Option<&'static str>> {
        let key = (Some(from.clone()), sensor.header.plant_id);
        let epoch = sensor.header.epoch;
        let known = self.sessions.get(&key).map(|s| s.epoch);
        if known != Some(epoch) {
            let src = (self.source_of)(from);
            if !self
                .source_rate
                .take(now, &src, self.cfg.limits.source_rate)
            {
                return Err(Some("source_rate"));
            }
            if known.is_none() {
                let held = self.by_source.get(&src).map_or(0, Vec::len);
                if held >= self.cfg.limits.max_sessions_per_source {
                    return Err(Some("source_session_cap"));
                }
                if !self.make_room(now) && !self.displace_for(from) {
                    return Err(Some("session_table_full"));
                }
                let v = self.by_source.entry(src.clone()).or_default();
                v.push((from.clone(), sensor.header.plant_id));
                let n = v.len();
                let fat = self.fattest.as_ref();
                if fat.is_none_or(|f| self.by_source.get(f).map_or(0, Vec::len) < n) {
                    self.fattest = Some(src);
                }
            }
        }
        let (cfg, base) = (&self.cfg, self.seq_base);
        let session = self.sessions.entry(key.clone()).or_insert_with(|| {
            self.counters.sessions_opened += 1;
            new_session(from.clone(), epoch, cfg, base)
        });
        if session.epoch != epoch {
            *session = new_session(from.clone(), epoch, cfg, base);
            self.counters.epoch_resets += 1;
        }
        Ok(key)
    }

    /// Keyed (`docs/PROTOCOL.md` §20): the session of the plant id. A sample that would open
    /// it, start a new epoch in it or move it to another address must carry a valid cookie
    /// for `from`; without one it is answered with a cookie reply (`Err(None)`). Older
    /// epochs than one seen for the plant id, and replays of the session's window, are
    /// refused before anything is sent.
    #[allow(clippy::type_complexity)]
    fn admit_keyed(
        &mut self,
        now: f64,
        from: &A,
        sensor: &SensorPacket,
        cookie: Option<&proto::cookie::Cookie>,
    ) -> Result<(Option<A>, u32), Option<&'static str>> {
        let (pid, epoch) = (sensor.header.plant_id, sensor.header.epoch);
        let key = (None, pid);
        if let Some(s) = self.sessions.get(&key) {
            if epoch < s.epoch {
                return Err(Some("old_epoch"));
            }
            if epoch == s.epoch {
                if !s.window.would_accept(sensor.header.seq) {
                    return Err(Some("replay"));
                }
                if s.addr == *from {
                    return Ok(key);
                }
            }
        }
        if self.epochs.get(&pid).is_some_and(|&e| epoch < e) {
            return Err(Some("old_epoch"));
        }
        let src = (self.source_of)(from);
        if !self
            .source_rate
            .take(now, &src, self.cfg.limits.source_rate)
        {
            return Err(Some("source_rate"));
        }
        let Some(secret) = &self.cookie_secret else {
            return Err(Some("no_cookie_secret"));
        };
        if !cookie.is_some_and(|c| secret.check(now, from, pid, epoch, c)) {
            let reply = proto::cookie::CookieReply {
                plant_id: pid,
                epoch,
                echo_sample_seq: sensor.sample_seq,
                cookie: secret.cookie(now, from, pid, epoch),
            };
            if let Some(k) = &self.key {
                let bytes = proto::cookie::reply(k, &reply, secs_to_ns(now));
                self.tx.push_back((from.clone(), bytes));
                self.counters.cookie_replies += 1;
            }
            return Err(None);
        }
        let (cfg, base) = (&self.cfg, self.seq_base);
        match self.sessions.get_mut(&key) {
            Some(s) if s.epoch == epoch => {
                s.addr = from.clone();
                self.counters.migrations += 1;
            }
            Some(s) => {
                *s = new_session(from.clone(), epoch, cfg, base);
                self.counters.epoch_resets += 1;
            }
            None => {
                if !self.make_room(now) {
                    return Err(Some("session_table_full"));
                }
                let s = new_session(from.clone(), epoch, &self.cfg, base);
                self.sessions.insert(key.clone(), s);
                self.counters.sessions_opened += 1;
            }
        }
        if self.epochs.len() < EPOCHS_KEPT || self.epochs.contains_key(&pid) {
            self.epochs.insert(pid, epoch);
        }
        Ok(key)
    }

    /// Make room for one more session; false if the table is full of live sessions.
    /// Idle sessions are looked for at most every [`IDLE_SCAN_EVERY`], so a flood of new
    /// plants does not scan the table per datagram.
    fn make_room(&mut self, now: f64) -> bool {
        if self.sessions.len() < self.cfg.max_sessions {
            return true;
        }
        if now >= self.next_idle_scan {
            self.next_idle_scan = now + IDLE_SCAN_EVERY;
            self.handle_timeout(now);
        }
        self.sessions.len() < self.cfg.max_sessions
    }
}

/// Shortest time (s) between two looks for idle sessions when a new plant finds the table
/// full.
pub const IDLE_SCAN_EVERY: f64 = 0.1;

/// Plant ids whose highest epoch a keyed controller remembers after their sessions end.
pub const EPOCHS_KEPT: usize = 65_536;

fn new_session<A>(addr: A, epoch: u64, cfg: &ControllerConfig, seq_base: u64) -> Session<A> {
    Session {
        addr,
        epoch,
        last_sample_seq: 0,
        last_rtt_seq: 0,
        last_seen: 0.0,
        tx_seq: seq_base,
        window: proto::auth::ReplayWindow::new(),
        tracker: cfg.tracker.build(),
        middleware: cfg.middleware.build(&cfg.gsm, &cfg.path),
        predictions: VecDeque::new(),
        validation: AddressValidation::default(),
        budget: crate::rate::Bucket::full(cfg.limits.cpu_budget),
    }
}

/// The source of a socket address: its IP address, an IPv6 address's /64, port 0 (an
/// IPv4-mapped address is its IPv4 one), as netem-proxy's per-source caps take it.
pub fn source_of_socket(a: &std::net::SocketAddr) -> std::net::SocketAddr {
    std::net::SocketAddr::new(crate::proxy_core::source_of_addr(a), 0)
}

/// Whether `session` takes `sensor` (`len` bytes, at `now`), else the reason it drops it:
/// a replay (`keyed`), a stale or jumping sample, or a session over its handling budget.
/// Every datagram that passed the replay window counts towards the address's validation.
fn take_sample<A>(
    keyed: bool,
    limits: &Limits,
    session: &mut Session<A>,
    sensor: &SensorPacket,
    len: usize,
    now: f64,
) -> Result<(), &'static str> {
    if keyed && !session.window.accept(sensor.header.seq) {
        return Err("replay");
    }
    session.validation.on_received(len);
    session.validation.on_applied(sensor.applied_sample_seq);
    if sensor.sample_seq <= session.last_sample_seq {
        return Err("stale");
    }
    // Over its handling budget: not decided on (the plant's next sample may be).
    if !session.budget.refill(now, limits.cpu_budget) {
        return Err("cpu_budget");
    }
    // A jump no real plant makes (46 h of samples at 10 ms): garbage that would
    // otherwise make every later genuine sample "stale".
    if session.last_sample_seq > 0
        && sensor.sample_seq - session.last_sample_seq > MAX_SAMPLE_SEQ_JUMP
    {
        return Err("seq_jump");
    }
    Ok(())
}

/// The answer to `sensor`: `decision`'s command, the session's `seq`, stamped `now_ns`
/// (received and sent; the I/O layer restamps the send as the datagram leaves).
fn answer_to(sensor: &SensorPacket, decision: &Decision, seq: u64, now_ns: u64) -> ControlPacket {
    ControlPacket {
        header: Header {
            plant_id: sensor.header.plant_id,
            epoch: sensor.header.epoch,
            seq,
            send_time_ns: now_ns,
        },
        echo_sample_seq: sensor.sample_seq,
        echo_sample_time_ns: sensor.sample_time_ns,
        cmd: decision.cmd,
        ctrl_recv_ns: now_ns,
        ctrl_send_ns: now_ns,
        flags: if decision.done { FLAG_DONE } else { 0 },
    }
}

/// The reply's bytes (`answer` with `plan`, sealed with `key`), as much of it as the
/// address's `validation` allows: the answer without its plan if only that fits
/// (`plans_withheld`), `None` if not even that.
fn reply_bytes(
    key: Option<&proto::auth::Key>,
    validation: &AddressValidation,
    counters: &mut ControllerCounters,
    answer: ControlPacket,
    plan: Option<Plan>,
) -> Option<Vec<u8>> {
    let reply = match plan {
        Some(plan) => Packet::Reference(ReferencePacket { answer, plan }),
        None => Packet::Control(answer),
    };
    let buf = sealed(key, &reply);
    if validation.allows(buf.len()) {
        if let Some(plan) = plan {
            counters.plans += 1;
            counters.plan_points += plan.len() as u64;
        }
        return Some(buf);
    }
    // Unvalidated address over its budget: the answer without its plan if that fits,
    // else nothing.
    let plain = sealed(key, &Packet::Control(answer));
    if plan.is_none() || !validation.allows(plain.len()) {
        return None;
    }
    counters.plans_withheld += 1;
    Some(plain)
}

/// `p` encoded, and sealed with `key` if there is one.
fn sealed(key: Option<&proto::auth::Key>, p: &Packet) -> Vec<u8> {
    let mut buf = Vec::with_capacity(wire::MAX_DATAGRAM);
    wire::encode(p, &mut buf);
    if let Some(k) = key {
        proto::auth::seal(k, &mut buf);
    }
    buf
}

/// The control law of one sample: the middleware around the tracker, and the plan the
/// middleware gives, if any.
fn decide<A>(
    cfg: &ControllerConfig,
    s: &mut Session<A>,
    sensor: &SensorPacket,
    now: f64,
) -> (Decision, Option<Plan>) {
    let mw = &mut s.middleware;
    if sensor.rtt_sample_seq > s.last_rtt_seq {
        s.last_rtt_seq = sensor.rtt_sample_seq;
        mw.handle_rtt(sensor.last_rtt_s.min(RTT_CEILING));
    }
    let measured_vel = cfg.drive.body_velocity(sensor.wheel_speeds);
    let pose = sensor.pose;
    let sample_t = sensor.sample_time_ns as f64 * 1e-9;
    let prediction_error = close_prediction(&mut s.predictions, sensor, measured_vel);
    mw.handle_sample(
        now,
        &Sample {
            seq: sensor.sample_seq,
            t: sample_t,
            applied_seq: sensor.applied_sample_seq,
            pose,
            applied: sensor.applied,
            measured: measured_vel,
        },
    );
    let predicted = mw.poll_pose();
    if mw.predicts() {
        if s.predictions.len() == PREDICTIONS_PENDING {
            s.predictions.pop_front();
        }
        s.predictions
            .push_back((sensor.sample_seq, sample_t, predicted));
    }
    for p in mw.poll_walk() {
        s.tracker.compute(*p, &cfg.path);
    }
    let out = s.tracker.compute(predicted, &cfg.path);
    let done = cfg.path.at_goal(pose.x, pose.y, cfg.goal_radius);
    let (cmd, plan) = if done {
        (Command::STOP, None)
    } else {
        mw.handle_tracker(&out);
        let cmd = mw.poll_command();
        (cmd, mw.poll_reference(&*s.tracker, &cfg.path))
    };
    let cmd = if cmd.is_finite() { cmd } else { Command::STOP };
    let decision = Decision {
        plant_id: sensor.header.plant_id,
        sample_seq: sensor.sample_seq,
        measured: pose,
        predicted,
        tau_hat: mw.tau_hat(),
        curvature: out.curvature,
        k_new: mw.k_new(out.curvature),
        tracker_cmd: out.cmd,
        cmd,
        done,
        prediction_error,
        plan_points: plan.map_or(0, |p| p.len()),
        plan_span: plan.map_or(0.0, |p| p.end_s()),
    };
    (decision, plan)
}

/// The error of the prediction `sensor` closes: the sample reports the RTT of the command
/// the robot applies, so its prediction is checked, and older ones (overtaken, or lost)
/// are forgotten.
fn close_prediction(
    predictions: &mut VecDeque<(u64, f64, Pose)>,
    sensor: &SensorPacket,
    measured_vel: Command,
) -> Option<f64> {
    let mut closed = None;
    while let Some(&p) = predictions.front() {
        if p.0 > sensor.rtt_sample_seq {
            break;
        }
        predictions.pop_front();
        if p.0 == sensor.rtt_sample_seq {
            closed = Some(p);
        }
    }
    closed.and_then(|(_, t0, predicted)| {
        landing_error(
            predicted,
            t0 + sensor.last_rtt_s,
            sensor.sample_time_ns as f64 * 1e-9,
            sensor.pose,
            measured_vel,
        )
    })
}

/// Longest gap (s) from a command's landing to the next sample that is carried back.
pub const LANDING_GAP_MAX: f64 = 0.1;

/// Distance from `predicted` to the pose at `landed` (plant clock, s), from a sample of
/// `pose` at `sample_t` moving at `vel`: the sample is carried back over the gap with the
/// unicycle (stop-and-wait samples within a period of the landing).
fn landing_error(
    predicted: Pose,
    landed: f64,
    sample_t: f64,
    pose: Pose,
    vel: Command,
) -> Option<f64> {
    let gap = sample_t - landed;
    if !(gap.is_finite() && (-1e-6..=LANDING_GAP_MAX).contains(&gap)) {
        return None;
    }
    let back = crate::gsm::fp_predict(pose, Command::new(-vel.v, -vel.omega), gap);
    let e = (back.x - predicted.x).hypot(back.y - predicted.y);
    e.is_finite().then_some(e)
}

#[cfg(test)]
mod bounds_tests;
#[cfg(test)]
mod budget_tests;
#[cfg(test)]
mod keyed_tests;
