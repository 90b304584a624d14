//! The plant's session core: the UGV in "physical" time, the sampling schedule,
//! stop-and-wait with resend, the command watchdog, ground-truth logging and costs.
//!
//! No I/O and no clock: the caller passes `now` (seconds on the plant's clock, starting at
//! 0 and non-decreasing). Call order, in a loop:
//!
//! 1. `handle_datagram(now, bytes)` for every datagram that arrives (the command takes
//!    effect at `now`, the physics having been advanced to `now` under the old command);
//! 2. `handle_timeout(now)` whenever `now >= poll_timeout()`;
//! 3. after either, drain `poll_transmit()` (sensor packets to send) and `poll_row()`
//!    (ground-truth trajectory rows); stop when `finished()` is `Some`;
//! 4. optionally, when nothing else is due, `handle_idle()`: it integrates a copy of the
//!    robot ahead to the next tick, which that tick then adopts instead of integrating, so
//!    the sample leaves sooner (the same trajectory; a command that lands first discards
//!    the copy). The virtual-clock simulator does not call it.
//!
//! Sampling: ticks at `k T`. At a tick the plant logs its true state and, if the command
//! answering its last sample has arrived (or none was ever sent), takes a new sample and
//! sends it (stop-and-wait, docs/PROTOCOL.md). If no answer arrives within the resend timeout
//! (RTO, derived from the measured RTTs like TCP's), a fresh sample is sent instead. A
//! command is applied only if it answers a sample newer than the one the held command
//! answered, so stale and duplicated commands are never applied. The watchdog stops the
//! robot when no command has been applied for `watchdog` seconds.

use crate::cost::{CostAccumulator, CostWeights};
use crate::drops::DropCounters;
use crate::geom::{Command, Pose};
use crate::path::Path;
use crate::reservoir::Reservoir;
use crate::ugv::{CameraNoise, Lookahead, Ugv, UgvParams};
use crate::wire::{self, Header, Packet, SensorPacket, FLAG_DONE};
use std::collections::VecDeque;

/// Plant configuration.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    pub plant_id: u32,
    /// Session epoch; a restarted plant must pick a new one.
    pub epoch: u64,
    /// Sampling period `T` (s).
    pub period: f64,
    /// Stop the robot when no command has been applied for this long (s).
    pub watchdog: f64,
    /// Resend timeout before any RTT was measured (s; `plant --resend-initial`, default
    /// 1 s as RFC 6298's initial RTO: longer than any RTT of the builtin law plus the
    /// +0.35 s case, so the first sample is not resent needlessly), and the bounds of the
    /// RTT-derived timeout (s).
    pub rto_initial: f64,
    pub rto_min: f64,
    pub rto_max: f64,
    /// Arrival radius at the path's end (m), see [`Path::at_goal`].
    pub goal_radius: f64,
    /// Give up after this much time (s).
    pub max_time: f64,
    /// Camera noise seed; `None` = noiseless measurements.
    pub noise_seed: Option<u64>,
    /// Cost weights for `J`.
    pub weights: CostWeights,
    /// Shared key: authenticate every packet (see [`crate::auth`]); `None` = plain.
    pub key: Option<std::sync::Arc<crate::auth::Key>>,
    /// Most RTTs kept in order in [`PlantCounters::rtts`] (the statistics do not need them).
    pub rtt_log_max: usize,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            plant_id: 1,
            epoch: 1,
            period: 0.010,
            watchdog: 1.0,
            rto_initial: 1.0,
            rto_min: 0.05,
            rto_max: 1.0,
            goal_radius: 0.05,
            max_time: 300.0,
            noise_seed: None,
            weights: DEFAULT_WEIGHTS,
            key: None,
            rtt_log_max: 1 << 16,
        }
    }
}

/// Weights of `J` normalised, as in the dissertation, so that the no-delay, no-middleware
/// run of the builtin `ispace` path scores `J = 1` in equal halves: `w1 = 0.5 / J1_0`,
/// `w2 = 0.5 / J2_0`, with `J1_0 = 0.035074 m s` and `J2_0 = 18.27 s` from the
/// deterministic virtual-time run (`common::sim`, zero network delay, T = 10 ms). A unit
/// test re-derives them from that run. (The dissertation's own path gave 8.8652, 0.0272.)
pub const DEFAULT_WEIGHTS: CostWeights = CostWeights {
    w1: 14.2555,
    w2: 0.027367,
};

/// One ground-truth row, logged at every sampling tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    pub t: f64,
    pub pose: Pose,
    /// Actual body velocity.
    pub vel: Command,
    /// The held command.
    pub cmd: Command,
    /// Last measured RTT (s), NaN before the first.
    pub rtt: f64,
    /// Distance to the path (m).
    pub dist: f64,
    /// Arc length of the closest path point (m).
    pub progress: f64,
}

impl TrajectoryRow {
    pub const CSV_HEADER: &'static str = "t,x,y,phi,v,omega,v_ref,omega_ref,rtt,dist";

    /// The row as CSV (no newline).
    pub fn to_csv(&self) -> String {
        format!(
            "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            self.t,
            self.pose.x,
            self.pose.y,
            self.pose.phi,
            self.vel.v,
            self.vel.omega,
            self.cmd.v,
            self.cmd.omega,
            self.rtt,
            self.dist
        )
    }
}

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finish {
    pub reached_goal: bool,
    /// Plant time at the end (s).
    pub t: f64,
    pub why: FinishReason,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FinishReason {
    /// The true position arrived at the goal.
    Goal,
    /// The controller flagged the path done.
    ControllerDone,
    /// `max_time` elapsed.
    Timeout,
    /// The caller stopped the run (shutdown).
    Stopped,
}

/// Counters kept by the plant core.
#[derive(Debug, Clone, Default)]
pub struct PlantCounters {
    pub samples: u64,
    pub resends: u64,
    pub commands_applied: u64,
    pub watchdog_stops: u64,
    pub drops: DropCounters,
    /// The first [`PlantConfig::rtt_log_max`] RTTs measured, in order (s), for timing
    /// benchmarks that pair them with the proxy's delays.
    pub rtts: Vec<f64>,
    /// Every RTT measured (s), in bounded memory: exact count, mean, std, min and max;
    /// quantiles exact up to [`RTT_SAMPLE_KEPT`] RTTs, from a uniform sample beyond.
    pub rtt: Reservoir,
}

/// Longest coast-down simulated after the run ends (s).
pub const SETTLE_MAX: f64 = 5.0;

/// RTTs sampled for the quantiles of the summary (160 kB; 200 s of a run at 10 ms exactly).
pub const RTT_SAMPLE_KEPT: usize = 20_000;
/// Sent samples remembered, to check echoes against.
const SENT_WINDOW: usize = 64;

#[derive(Debug, Clone, Copy)]
struct Sent {
    sample_seq: u64,
    t: f64,
    time_ns: u64,
}

/// The plant's session state machine. See the module docs for the call order.
pub struct PlantCore {
    cfg: PlantConfig,
    ugv: Ugv,
    /// The robot integrated ahead to the next tick ([`PlantCore::handle_idle`]).
    ahead: Lookahead,
    path: Path,
    noise: Option<CameraNoise>,
    t: f64,
    next_tick: f64,
    tick_index: u64,
    outstanding: Option<Sent>,
    sent: VecDeque<Sent>,
    next_sample_seq: u64,
    next_packet_seq: u64,
    applied_sample_seq: u64,
    last_applied_at: f64,
    srtt: Option<(f64, f64)>,
    last_rtt: Option<(u64, f64)>,
    costs: CostAccumulator,
    counters: PlantCounters,
    tx: VecDeque<Vec<u8>>,
    rows: VecDeque<TrajectoryRow>,
    finished: Option<Finish>,
    coast: f64,
    /// With a key: every packet is sealed/opened and commands pass a replay window.
    auth: Option<(std::sync::Arc<crate::auth::Key>, crate::auth::ReplayWindow)>,
    /// Arc length of the last closest point (the hint of the next search).
    progress_hint: f64,
}

/// Convert seconds on a local clock to the wire's nanoseconds (saturating at 0).
pub fn secs_to_ns(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

impl PlantCore {
    /// A robot at rest at the start of `path`, at time 0.
    pub fn new(cfg: PlantConfig, params: UgvParams, path: Path) -> Self {
        let ugv = Ugv::new(params, path.start_pose());
        let noise = cfg.noise_seed.map(CameraNoise::ispace);
        let cfg_key = cfg.key.clone();
        Self {
            cfg,
            ugv,
            ahead: Lookahead::default(),
            path,
            noise,
            t: 0.0,
            next_tick: 0.0,
            tick_index: 0,
            outstanding: None,
            sent: VecDeque::with_capacity(SENT_WINDOW),
            next_sample_seq: 1,
            next_packet_seq: 1,
            applied_sample_seq: 0,
            last_applied_at: 0.0,
            srtt: None,
            last_rtt: None,
            costs: CostAccumulator::new(),
            counters: PlantCounters {
                rtt: Reservoir::new(RTT_SAMPLE_KEPT),
                ..PlantCounters::default()
            },
            tx: VecDeque::new(),
            rows: VecDeque::new(),
            finished: None,
            coast: 0.0,
            auth: cfg_key.map(|k| (k, crate::auth::ReplayWindow::new())),
            progress_hint: 0.0,
        }
    }

    /// Authenticate every packet with `key` (see [`crate::auth`]); call before the first
    /// `handle_*`. Commands then also pass a replay window on their header `seq`.
    pub fn set_key(&mut self, key: std::sync::Arc<crate::auth::Key>) {
        self.auth = Some((key, crate::auth::ReplayWindow::new()));
    }

    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn ugv(&self) -> &Ugv {
        &self.ugv
    }

    pub fn counters(&self) -> &PlantCounters {
        &self.counters
    }

    /// `J1` so far.
    pub fn j1(&self) -> f64 {
        self.costs.j1()
    }

    /// Physical time reached (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    pub fn finished(&self) -> Option<Finish> {
        self.finished
    }

    /// The resend timeout in force (s).
    pub fn rto(&self) -> f64 {
        match self.srtt {
            None => self.cfg.rto_initial,
            Some((srtt, rttvar)) => (srtt + 4.0 * rttvar)
                .max(1.25 * srtt)
                .clamp(self.cfg.rto_min, self.cfg.rto_max),
        }
    }

    /// Last measured RTT (s).
    pub fn last_rtt(&self) -> Option<f64> {
        self.last_rtt.map(|(_, r)| r)
    }

    /// Next instant `handle_timeout` must be called.
    pub fn poll_timeout(&self) -> Option<f64> {
        if self.finished.is_some() {
            None
        } else {
            Some(self.next_tick)
        }
    }

    /// A sensor packet to send, if any.
    pub fn poll_transmit(&mut self) -> Option<Vec<u8>> {
        self.tx.pop_front()
    }

    /// A ground-truth row to log, if any.
    pub fn poll_row(&mut self) -> Option<TrajectoryRow> {
        self.rows.pop_front()
    }

    /// Whether a tick at `t` (not before [`PlantCore::poll_timeout`]) would send a sample:
    /// the last one was answered, or its resend timeout has passed by `t`.
    pub fn samples_at(&self, t: f64) -> bool {
        self.finished.is_none()
            && match self.outstanding {
                None => true,
                Some(s) => t - s.t >= self.rto(),
            }
    }

    /// Idle work (call order, step 4): integrate a copy of the robot to the next tick.
    pub fn handle_idle(&mut self) {
        if self.finished.is_none() {
            self.ahead.prepare(&self.ugv, self.t, self.next_tick);
        }
    }

    fn set_command(&mut self, cmd: Command) {
        self.ahead.invalidate();
        self.ugv.set_command(cmd);
    }

    fn advance_to(&mut self, now: f64) {
        if let Some(at) = self.ahead.adopt(&mut self.ugv, self.t, now) {
            self.t = at;
        }
        if now > self.t {
            self.ugv.step(now - self.t);
            self.t = now;
        }
    }

    /// Sampling tick(s) due at `now`.
    pub fn handle_timeout(&mut self, now: f64) {
        if self.finished.is_some() || now < self.next_tick {
            return;
        }
        self.advance_to(now);
        let truth = self.ugv.pose();
        // One closest-point search per tick (for J1 and the progress), from the last one.
        let nearest = self.path.nearest_from(truth.x, truth.y, self.progress_hint);
        self.progress_hint = nearest.d;
        let dist = self.costs.handle_distance(now, nearest.distance);
        let progress = nearest.d;
        self.rows.push_back(TrajectoryRow {
            t: now,
            pose: truth,
            vel: self.ugv.body_velocity(),
            cmd: self.ugv.command(),
            rtt: self.last_rtt().unwrap_or(f64::NAN),
            dist,
            progress,
        });
        // The next tick is the first multiple of T strictly after now.
        let mut k = ((now / self.cfg.period).floor() as u64).max(self.tick_index) + 1;
        while k as f64 * self.cfg.period <= now {
            k += 1;
        }
        self.tick_index = k;
        self.next_tick = k as f64 * self.cfg.period;

        if self.path.at_goal(truth.x, truth.y, self.cfg.goal_radius) {
            self.finish(now, true, FinishReason::Goal);
            return;
        }
        if now >= self.cfg.max_time {
            self.finish(now, false, FinishReason::Timeout);
            return;
        }
        if now - self.last_applied_at > self.cfg.watchdog && self.ugv.command() != Command::STOP {
            self.set_command(Command::STOP);
            self.counters.watchdog_stops += 1;
        }
        if self.samples_at(now) {
            if self.outstanding.is_some() {
                self.counters.resends += 1;
            }
            self.send_sample(now);
        }
    }

    fn send_sample(&mut self, now: f64) {
        let truth = self.ugv.pose();
        let pose = match self.noise.as_mut() {
            Some(n) => n.measure(truth),
            None => truth,
        };
        let sample_seq = self.next_sample_seq;
        self.next_sample_seq += 1;
        let time_ns = secs_to_ns(now);
        let (rtt_sample_seq, last_rtt_s) = self.last_rtt.unwrap_or((0, 0.0));
        let packet = Packet::Sensor(SensorPacket {
            header: self.header(time_ns),
            sample_seq,
            sample_time_ns: time_ns,
            pose,
            applied_sample_seq: self.applied_sample_seq,
            applied: self.ugv.command(),
            wheel_speeds: self.ugv.wheel_speeds(),
            rtt_sample_seq,
            last_rtt_s,
        });
        let mut buf = Vec::with_capacity(wire::MAX_DATAGRAM);
        wire::encode(&packet, &mut buf);
        if let Some((key, _)) = &self.auth {
            crate::auth::seal(key, &mut buf);
        }
        self.tx.push_back(buf);
        let sent = Sent {
            sample_seq,
            t: now,
            time_ns,
        };
        if self.sent.len() == SENT_WINDOW {
            self.sent.pop_front();
        }
        self.sent.push_back(sent);
        self.outstanding = Some(sent);
        self.counters.samples += 1;
    }

    fn header(&mut self, send_time_ns: u64) -> Header {
        let seq = self.next_packet_seq;
        self.next_packet_seq += 1;
        Header {
            plant_id: self.cfg.plant_id,
            epoch: self.cfg.epoch,
            seq,
            send_time_ns,
        }
    }

    /// A datagram arrived at `now`. Returns `true` if it was applied as a command.
    pub fn handle_datagram(&mut self, now: f64, bytes: &[u8]) -> bool {
        self.advance_to(now);
        let key = self.auth.as_ref().map(|(k, _)| &**k);
        let ctrl = match crate::auth::decode(key, bytes) {
            Ok(Packet::Control(c)) => c,
            Ok(Packet::Sensor(_)) => return self.drop("wrong_kind"),
            Err(e) => return self.drop(e.reason()),
        };
        if ctrl.header.plant_id != self.cfg.plant_id {
            return self.drop("wrong_plant");
        }
        if ctrl.header.epoch != self.cfg.epoch {
            return self.drop("wrong_epoch");
        }
        if let Some((_, window)) = self.auth.as_mut() {
            if !window.accept(ctrl.header.seq) {
                return self.drop("replay");
            }
        }
        if self.finished.is_some() {
            return self.drop("after_finish");
        }
        if ctrl.echo_sample_seq <= self.applied_sample_seq {
            return self.drop("stale");
        }
        let Some(sent) = self
            .sent
            .iter()
            .rev()
            .find(|s| s.sample_seq == ctrl.echo_sample_seq)
            .copied()
        else {
            // Not a sample we sent (recently): too old to remember, or forged.
            return self.drop("unknown_sample");
        };
        if sent.time_ns != ctrl.echo_sample_time_ns {
            return self.drop("echo_mismatch");
        }
        // Apply at the arrival instant, or at the core's clock if that is later (an arrival
        // instant from a clock conversion may precede it by microseconds): the command
        // lands there and the RTT ends there, so it is never negative.
        let landed = now.max(self.t);
        self.set_command(ctrl.cmd);
        self.applied_sample_seq = ctrl.echo_sample_seq;
        self.last_applied_at = landed;
        self.counters.commands_applied += 1;
        let rtt = landed - sent.t;
        self.record_rtt(sent.sample_seq, rtt);
        if self.outstanding.map(|o| o.sample_seq) == Some(sent.sample_seq) {
            self.outstanding = None;
        }
        if ctrl.flags & FLAG_DONE != 0 {
            let truth = self.ugv.pose();
            let near = self
                .path
                .at_goal(truth.x, truth.y, 2.0 * self.cfg.goal_radius);
            self.finish(now, near, FinishReason::ControllerDone);
        }
        true
    }

    fn record_rtt(&mut self, sample_seq: u64, rtt: f64) {
        self.last_rtt = Some((sample_seq, rtt));
        if self.counters.rtts.len() < self.cfg.rtt_log_max {
            self.counters.rtts.push(rtt);
        }
        self.counters.rtt.push(rtt);
        self.srtt = Some(match self.srtt {
            None => (rtt, rtt / 2.0),
            Some((srtt, rttvar)) => {
                let rttvar = 0.75 * rttvar + 0.25 * (srtt - rtt).abs();
                (0.875 * srtt + 0.125 * rtt, rttvar)
            }
        });
    }

    /// Count a datagram the caller rejected before it reached the core (e.g. wrong source).
    pub fn count_drop(&mut self, reason: &'static str) {
        self.counters.drops.count(reason);
    }

    fn drop(&mut self, reason: &'static str) -> bool {
        self.counters.drops.count(reason);
        false
    }

    /// End the run now (shutdown): the robot is stopped.
    pub fn stop(&mut self, now: f64) {
        self.advance_to(now);
        if self.finished.is_none() {
            self.finish(now, false, FinishReason::Stopped);
        }
    }

    fn finish(&mut self, now: f64, reached_goal: bool, why: FinishReason) {
        self.set_command(Command::STOP);
        self.finished = Some(Finish {
            reached_goal,
            t: now,
            why,
        });
        self.settle();
    }

    /// After the run: let the stopped robot come to rest (at most [`SETTLE_MAX`] s of
    /// physical time), logging a row every period, so the log ends with the robot at rest
    /// and the summary can report how far it coasted. Costs are not accumulated here.
    fn settle(&mut self) {
        let start = self.ugv.pose();
        let t_end = self.t + SETTLE_MAX;
        while self.t < t_end {
            let vel = self.ugv.body_velocity();
            let [w_r, w_l] = self.ugv.wheel_speeds();
            if vel.v.abs() < 1e-4 && vel.omega.abs() < 1e-3 && w_r.abs().max(w_l.abs()) < 1e-2 {
                break;
            }
            let t = self.t + self.cfg.period;
            self.advance_to(t);
            let pose = self.ugv.pose();
            let nearest = self.path.nearest_from(pose.x, pose.y, self.progress_hint);
            self.progress_hint = nearest.d;
            self.rows.push_back(TrajectoryRow {
                t,
                pose,
                vel: self.ugv.body_velocity(),
                cmd: self.ugv.command(),
                rtt: self.last_rtt().unwrap_or(f64::NAN),
                dist: nearest.distance,
                progress: nearest.d,
            });
        }
        let end = self.ugv.pose();
        self.coast = (end.x - start.x).hypot(end.y - start.y);
    }

    /// The run's summary so far.
    pub fn summary(&self) -> PlantSummary {
        let rtt = self.counters.rtt.summary();
        let j1 = self.costs.j1();
        let j2 = self.finished.map(|f| f.t).unwrap_or(self.t);
        let d = &self.counters.drops;
        PlantSummary {
            reached_goal: self.finished.map(|f| f.reached_goal).unwrap_or(false),
            finish: self.finished.map(|f| format!("{:?}", f.why).to_lowercase()),
            j1,
            j2,
            j: self.cfg.weights.j(j1, j2),
            w1: self.cfg.weights.w1,
            w2: self.cfg.weights.w2,
            samples: self.counters.samples,
            commands_applied: self.counters.commands_applied,
            resends: self.counters.resends,
            watchdog_stops: self.counters.watchdog_stops,
            rtt_count: rtt.count as u64,
            rtt_mean_s: rtt.mean,
            rtt_std_s: rtt.std,
            rtt_p50_s: rtt.p50,
            rtt_p99_s: rtt.p99,
            rtt_min_s: rtt.min,
            rtt_max_s: rtt.max,
            dropped_malformed: d.total() - d.sum_of(NON_MALFORMED),
            dropped_stale: d.get("stale"),
            drops: d.clone(),
            path: self.path.name().to_string(),
            path_length_m: self.path.length(),
            period_s: self.cfg.period,
            final_pose: self.ugv.pose(),
            coast_m: self.coast,
            middleware: String::new(),
            rtt_model: String::new(),
        }
    }
}

/// Drop reasons that are not malformed datagrams.
const NON_MALFORMED: &[&str] = &[
    "stale",
    "wrong_source",
    "wrong_kind",
    "wrong_plant",
    "wrong_epoch",
    "after_finish",
    "unknown_sample",
    "echo_mismatch",
];

/// The plant's run summary (`plant --summary-json`). Seconds and metres.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PlantSummary {
    pub reached_goal: bool,
    pub finish: Option<String>,
    pub j1: f64,
    pub j2: f64,
    pub j: f64,
    pub w1: f64,
    pub w2: f64,
    pub samples: u64,
    pub commands_applied: u64,
    pub resends: u64,
    pub watchdog_stops: u64,
    pub rtt_count: u64,
    pub rtt_mean_s: f64,
    pub rtt_std_s: f64,
    pub rtt_p50_s: f64,
    pub rtt_p99_s: f64,
    pub rtt_min_s: f64,
    pub rtt_max_s: f64,
    pub dropped_malformed: u64,
    pub dropped_stale: u64,
    pub drops: DropCounters,
    pub path: String,
    pub path_length_m: f64,
    pub period_s: f64,
    pub final_pose: Pose,
    /// Distance the robot coasted from the end of the run to rest (m).
    pub coast_m: f64,
    /// Labels given by the caller (the plant cannot know them).
    pub middleware: String,
    pub rtt_model: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::ControlPacket;

    fn plant() -> PlantCore {
        PlantCore::new(
            PlantConfig::default(),
            UgvParams::ana2(),
            Path::builtin("turn90").unwrap(),
        )
    }

    fn sensor(bytes: &[u8]) -> SensorPacket {
        match wire::decode(bytes).unwrap() {
            Packet::Sensor(s) => s,
            other => panic!("{other:?}"),
        }
    }

    fn reply(s: &SensorPacket, v: f64) -> Vec<u8> {
        let p = Packet::Control(ControlPacket {
            header: Header {
                plant_id: s.header.plant_id,
                epoch: s.header.epoch,
                seq: s.sample_seq,
                send_time_ns: 0,
            },
            echo_sample_seq: s.sample_seq,
            echo_sample_time_ns: s.sample_time_ns,
            cmd: Command::new(v, 0.0),
            ctrl_recv_ns: 0,
            ctrl_send_ns: 0,
            flags: 0,
        });
        let mut buf = Vec::new();
        wire::encode(&p, &mut buf);
        buf
    }

    /// Drive a core through 2 s of ticks `late` after their instants, each sample answered
    /// `rtt` later, calling `handle_idle` after every event when `idle`. Returns the rows.
    fn drive(idle: bool, late: impl Fn(u64) -> f64, rtt: f64) -> Vec<TrajectoryRow> {
        let (rows, adopted) = drive_counting(idle, late, rtt);
        assert_eq!(adopted > 300, idle, "{adopted} ticks adopted the copy");
        rows
    }

    fn drive_counting(
        idle: bool,
        late: impl Fn(u64) -> f64,
        rtt: f64,
    ) -> (Vec<TrajectoryRow>, u64) {
        let mut p = plant();
        let mut rows = Vec::new();
        let mut pending: Option<(f64, SensorPacket)> = None;
        for _ in 0..400 {
            let tick = p.poll_timeout().unwrap();
            let at = tick + late((tick / 0.01).round() as u64);
            if let Some((t, s)) = pending.take() {
                if t <= at {
                    assert!(
                        p.handle_datagram(t, &reply(&s, 0.1 + 0.05 * (s.sample_seq % 4) as f64))
                    );
                    if idle {
                        p.handle_idle();
                    }
                } else {
                    pending = Some((t, s));
                }
            }
            p.handle_timeout(at);
            if let Some(b) = p.poll_transmit() {
                pending = Some((at + rtt, sensor(&b)));
            }
            rows.extend(std::iter::from_fn(|| p.poll_row()));
            if idle {
                p.handle_idle();
            }
        }
        (rows, p.ahead.adopted())
    }

    #[test]
    fn integrating_ahead_while_idle_gives_the_same_trajectory() {
        // On time: the tick adopts the copy, integrated over the same interval: identical.
        let on_time = |_| 0.0;
        let (a, b) = (drive(false, on_time, 0.037), drive(true, on_time, 0.037));
        // Debug text: bit-for-bit, with the NaN RTT of the rows before the first answer.
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
        // Late ticks (as under tokio's timer): the copy covers up to the tick instant and the
        // rest is integrated at the tick, so only the sub-step tiling differs.
        let late = |k: u64| 1e-4 * ((k * 7919) % 13) as f64;
        let (a, b) = (drive(false, late, 0.0231), drive(true, late, 0.0231));
        assert_eq!(a.len(), b.len());
        let worst = a
            .iter()
            .zip(&b)
            .map(|(a, b)| (a.pose.x - b.pose.x).hypot(a.pose.y - b.pose.y))
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "largest position difference {worst} m");
        assert!(a.iter().zip(&b).all(|(a, b)| a.t == b.t && a.cmd == b.cmd));
    }

    #[test]
    fn samples_at_tells_whether_a_tick_would_send() {
        let mut p = plant();
        assert!(p.samples_at(0.0), "nothing outstanding");
        p.handle_timeout(0.0);
        let s1 = sensor(&p.poll_transmit().unwrap());
        assert!(!p.samples_at(0.01), "waiting for the answer");
        assert!(p.samples_at(p.rto()), "the resend timeout has passed");
        assert!(p.handle_datagram(0.005, &reply(&s1, 0.1)));
        assert!(p.samples_at(0.01), "answered");
        p.handle_timeout(0.01);
        assert!(p.poll_transmit().is_some(), "and the tick did send");
    }

    #[test]
    fn a_command_landing_after_the_copy_was_made_is_not_lost() {
        let mut p = plant();
        p.handle_timeout(0.0);
        let s1 = sensor(&p.poll_transmit().unwrap());
        p.handle_idle();
        assert!(p.handle_datagram(0.004, &reply(&s1, 0.3)));
        p.handle_timeout(0.01);
        assert_eq!(p.ugv().command(), Command::new(0.3, 0.0));
        let mut q = plant();
        q.handle_timeout(0.0);
        q.poll_transmit().unwrap();
        assert!(q.handle_datagram(0.004, &reply(&s1, 0.3)));
        q.handle_timeout(0.01);
        assert_eq!(p.ugv().state, q.ugv().state);
    }

    #[test]
    fn stop_and_wait_sends_next_sample_at_the_first_tick_after_the_answer() {
        let mut p = plant();
        p.handle_timeout(0.0);
        let s1 = sensor(&p.poll_transmit().unwrap());
        assert_eq!(s1.sample_seq, 1);
        // Ticks while waiting send nothing.
        for k in 1..5 {
            p.handle_timeout(k as f64 * 0.01);
            assert!(p.poll_transmit().is_none());
        }
        assert!(p.handle_datagram(0.043, &reply(&s1, 0.2)));
        assert_eq!(p.ugv().command(), Command::new(0.2, 0.0));
        assert_eq!(p.poll_timeout(), Some(0.05));
        p.handle_timeout(0.05);
        let s2 = sensor(&p.poll_transmit().unwrap());
        assert_eq!(s2.sample_seq, 2);
        assert_eq!(s2.applied_sample_seq, 1);
        assert_eq!(s2.rtt_sample_seq, 1);
        assert!((s2.last_rtt_s - 0.043).abs() < 1e-12);
    }

    /// An arrival instant before the core's clock (a clock conversion a few microseconds
    /// off, or a late reading of a batch's stamps) lands the command at the core's clock:
    /// the RTT is never negative, so the next sample passes the controller's validation.
    #[test]
    fn an_arrival_before_the_cores_clock_lands_at_it_with_a_non_negative_rtt() {
        let mut p = plant();
        p.handle_timeout(0.0);
        p.poll_transmit().unwrap();
        // Unanswered: the resend at 1.2 s is the sample the reply answers.
        p.handle_timeout(1.2);
        let s1 = sensor(&p.poll_transmit().unwrap());
        let t_sample = p.time();
        assert_eq!(t_sample, 1.2);
        assert!(p.handle_datagram(t_sample - 300e-6, &reply(&s1, 0.2)));
        assert_eq!(p.time(), t_sample);
        let next = p.poll_timeout().unwrap();
        p.handle_timeout(next);
        let s2 = sensor(&p.poll_transmit().unwrap());
        assert_eq!(s2.rtt_sample_seq, s1.sample_seq);
        assert_eq!(s2.last_rtt_s, 0.0);
        assert!(crate::wire::decode(&{
            let mut b = Vec::new();
            wire::encode(&Packet::Sensor(s2), &mut b);
            b
        })
        .is_ok());
    }

    #[test]
    fn stale_duplicate_and_forged_commands_are_never_applied() {
        let mut p = plant();
        p.handle_timeout(0.0);
        let s1 = sensor(&p.poll_transmit().unwrap());
        let r1 = reply(&s1, 0.2);
        assert!(p.handle_datagram(0.02, &r1));
        // Duplicate.
        assert!(!p.handle_datagram(0.021, &r1));
        p.handle_timeout(0.03);
        let s2 = sensor(&p.poll_transmit().unwrap());
        // Forged echo time.
        let mut forged = s2;
        forged.sample_time_ns += 1;
        assert!(!p.handle_datagram(0.031, &reply(&forged, 0.9)));
        // A sample never sent.
        let mut future = s2;
        future.sample_seq = 99;
        assert!(!p.handle_datagram(0.032, &reply(&future, 0.9)));
        // Wrong epoch.
        let mut other = s2;
        other.header.epoch += 1;
        assert!(!p.handle_datagram(0.033, &reply(&other, 0.9)));
        // Garbage.
        assert!(!p.handle_datagram(0.034, b"garbage"));
        assert_eq!(p.ugv().command(), Command::new(0.2, 0.0));
        assert!(p.handle_datagram(0.05, &reply(&s2, 0.3)));
        // The old answer again, after a newer one: stale.
        assert!(!p.handle_datagram(0.06, &r1));
        let c = p.counters();
        assert_eq!(c.commands_applied, 2);
        assert_eq!(c.drops.get("stale"), 2);
        assert_eq!(c.drops.get("echo_mismatch"), 1);
        assert_eq!(c.drops.get("unknown_sample"), 1);
        assert_eq!(c.drops.get("wrong_epoch"), 1);
        let s = p.summary();
        assert_eq!(s.dropped_stale, 2);
        assert_eq!(s.dropped_malformed, 1);
    }

    #[test]
    fn resends_a_fresh_sample_after_the_timeout_and_watchdog_stops_the_robot() {
        let mut p = plant();
        p.handle_timeout(0.0);
        let s1 = sensor(&p.poll_transmit().unwrap());
        assert!(p.handle_datagram(0.01, &reply(&s1, 0.3)));
        // From now on nothing answers.
        let mut t = 0.01;
        let mut sent = vec![];
        while t < 2.5 {
            t = p.poll_timeout().unwrap();
            p.handle_timeout(t);
            while let Some(b) = p.poll_transmit() {
                sent.push(sensor(&b));
            }
        }
        // Initial RTO from one 10 ms RTT is clamped to rto_min (50 ms).
        assert!(sent.len() >= 10, "{} samples", sent.len());
        assert!(sent
            .windows(2)
            .all(|w| w[1].sample_seq == w[0].sample_seq + 1));
        assert!(p.counters().resends as usize >= sent.len() - 1);
        assert_eq!(p.ugv().command(), Command::STOP);
        assert_eq!(p.counters().watchdog_stops, 1);
        // The robot really stops: it comes to rest.
        let v = p.ugv().body_velocity().v;
        assert!(v.abs() < 0.01, "v = {v} after the watchdog");
    }

    #[test]
    fn stop_ends_the_run_with_the_robot_stopped() {
        let mut p = plant();
        p.handle_timeout(0.0);
        let s1 = sensor(&p.poll_transmit().unwrap());
        p.handle_datagram(0.01, &reply(&s1, 0.3));
        p.stop(0.5);
        assert_eq!(p.ugv().command(), Command::STOP);
        assert_eq!(p.finished().unwrap().why, FinishReason::Stopped);
        assert_eq!(p.poll_timeout(), None);
        // The log ends with the robot at rest, and the coast is reported.
        let last = std::iter::from_fn(|| p.poll_row()).last().unwrap();
        assert!(last.vel.v.abs() < 1e-3, "{last:?}");
        let s = p.summary();
        assert!(s.coast_m > 0.01 && s.coast_m < 0.2, "coast {}", s.coast_m);
        assert_eq!(s.j2, 0.5);
    }
}
