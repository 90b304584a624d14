//! The plant's protocol session ([`PlantSession`]): the sampling schedule, stop-and-wait
//! with resend, the command watchdog, trajectory rows, costs and the summary, over any
//! [`Robot`]. The call order is in the module docs of [`super`].

use super::record::NON_MALFORMED;
use super::{
    Finish, FinishReason, LoopMode, PlantConfig, PlantCounters, PlantMode, PlantSummary, Robot,
    RttEstimator, TrajectoryRow, RTT_SAMPLE_KEPT,
};
use crate::cost::CostAccumulator;
use crate::path::Path;
use crate::reservoir::Reservoir;
use crate::tracker::kanayama::PlanTracker;
use proto::auth::{Key, ReplayWindow};
use proto::geom::Command;
use proto::wire::{self, secs_to_ns, Header, Packet, Plan, SensorPacket, FLAG_DONE};
use std::collections::VecDeque;
use std::sync::Arc;

/// Longest coast-down after the run ends (s), for a robot that can coast ahead of the
/// clock ([`Robot::coast_to`]).
pub const SETTLE_MAX: f64 = 5.0;

/// Sent samples remembered, to check echoes against: in the stop-and-wait loop, and in
/// the periodic loop (10 s of samples at 10 ms: every sample of a round trip).
const SENT_WINDOW: usize = 64;
const SENT_WINDOW_PERIODIC: usize = 1024;

#[derive(Debug, Clone, Copy)]
struct Sent {
    sample_seq: u64,
    /// The sample's instant (s): where its RTT and its resend timeout start.
    t: f64,
    time_ns: u64,
}

/// The plant's session state machine over the robot `R`. See [`super`] for the call order.
pub struct PlantSession<R> {
    cfg: PlantConfig,
    robot: R,
    path: Path,
    /// The clock reached (s): the latest `now` handed in, or the end of the coast.
    t: f64,
    next_tick: f64,
    tick_index: u64,
    outstanding: Option<Sent>,
    sent: VecDeque<Sent>,
    next_sample_seq: u64,
    next_packet_seq: u64,
    applied_sample_seq: u64,
    last_applied_at: f64,
    rtt: RttEstimator,
    last_rtt: Option<(u64, f64)>,
    costs: CostAccumulator,
    counters: PlantCounters,
    tx: VecDeque<Vec<u8>>,
    rows: VecDeque<TrajectoryRow>,
    finished: Option<Finish>,
    coast: f64,
    /// With a key: every packet is sealed/opened and commands pass a replay window.
    auth: Option<(Arc<Key>, ReplayWindow)>,
    /// Arc length of the last closest point (the hint of the next search).
    progress_hint: f64,
    /// The robot reported a fault at the last tick ([`Robot::fault`]).
    faulted: bool,
    /// Commands held by the playout buffer ([`PlantMode::Hold`]) until their instants, in
    /// the order of their samples.
    held: VecDeque<(f64, wire::ControlPacket, Sent)>,
    /// Samples remembered ([`SENT_WINDOW`]).
    sent_window: usize,
    /// The plan being tracked ([`PlantMode::TrackPlans`]), anchored on its sample.
    plan: Option<PlanTracker>,
    /// The controller's cookie, sent with every sample until a command arrives
    /// ([`proto::cookie`]).
    cookie: Option<proto::cookie::Cookie>,
}

impl<R: Robot> PlantSession<R> {
    /// A session at time 0 of `robot` following `path`. With `cfg.key` every packet is
    /// authenticated (see [`proto::auth`]) and commands also pass a replay window on their
    /// header `seq`.
    pub fn with_robot(cfg: PlantConfig, robot: R, path: Path) -> Self {
        let auth = cfg.key.clone().map(|k| (k, ReplayWindow::new()));
        let rtt = RttEstimator::new(cfg.rto_initial, cfg.rto_min, cfg.rto_max);
        let sent_window = match cfg.loop_mode {
            LoopMode::StopAndWait => SENT_WINDOW,
            LoopMode::Periodic => SENT_WINDOW_PERIODIC,
        };
        Self {
            cfg,
            robot,
            path,
            t: 0.0,
            next_tick: 0.0,
            tick_index: 0,
            outstanding: None,
            sent: VecDeque::with_capacity(sent_window),
            sent_window,
            next_sample_seq: 1,
            next_packet_seq: 1,
            applied_sample_seq: 0,
            last_applied_at: 0.0,
            rtt,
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
            auth,
            progress_hint: 0.0,
            faulted: false,
            held: VecDeque::new(),
            plan: None,
            cookie: None,
        }
    }

    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The robot behind the session.
    pub fn robot(&self) -> &R {
        &self.robot
    }

    pub fn counters(&self) -> &PlantCounters {
        &self.counters
    }

    /// `J1` so far.
    pub fn j1(&self) -> f64 {
        self.costs.j1()
    }

    /// The clock reached (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    pub fn finished(&self) -> Option<Finish> {
        self.finished
    }

    /// The resend timeout in force (s).
    pub fn rto(&self) -> f64 {
        self.rtt.rto()
    }

    /// The RTT estimate behind [`PlantSession::rto`].
    pub fn rtt_estimator(&self) -> &RttEstimator {
        &self.rtt
    }

    /// Last measured RTT (s): after a `handle_datagram` that returned `true`, the RTT of
    /// that command.
    pub fn last_rtt(&self) -> Option<f64> {
        self.last_rtt.map(|(_, r)| r)
    }

    /// Next instant `handle_timeout` must be called.
    pub fn poll_timeout(&self) -> Option<f64> {
        if self.finished.is_some() {
            None
        } else {
            Some(
                self.held
                    .front()
                    .map_or(self.next_tick, |h| h.0.min(self.next_tick)),
            )
        }
    }

    /// A sensor packet to send, if any.
    pub fn poll_transmit(&mut self) -> Option<Vec<u8>> {
        self.tx.pop_front()
    }

    /// A trajectory row to log, if any.
    pub fn poll_row(&mut self) -> Option<TrajectoryRow> {
        self.rows.pop_front()
    }

    /// Whether a tick at `t` (not before [`PlantSession::poll_timeout`]) would send a
    /// sample: in the periodic loop every tick does; in the stop-and-wait loop, once the
    /// last one was answered (its answer arrived, even if the playout buffer holds it), or
    /// its resend timeout has passed by `t`.
    pub fn samples_at(&self, t: f64) -> bool {
        self.finished.is_none()
            && match (self.cfg.loop_mode, self.outstanding) {
                (LoopMode::Periodic, _) | (LoopMode::StopAndWait, None) => true,
                (LoopMode::StopAndWait, Some(s)) => t - s.t >= self.rto(),
            }
    }

    /// Idle work (call order, step 4): the robot may prepare for the next tick
    /// ([`Robot::handle_idle`]; the simulated UGV presteps to it).
    pub fn handle_idle(&mut self) {
        if self.finished.is_none() {
            self.robot.handle_idle(self.next_tick);
        }
    }

    fn advance_to(&mut self, now: f64) {
        self.robot.advance_to(now);
        if now > self.t {
            self.t = now;
        }
    }

    /// Append the row of the robot at `t` at `dist` from the path, `progress` along it.
    fn push_row(&mut self, t: f64, dist: f64, progress: f64) {
        self.rows.push_back(TrajectoryRow {
            t,
            pose: self.robot.pose(),
            vel: self.robot.body_velocity(),
            cmd: self.robot.command(),
            rtt: self.last_rtt().unwrap_or(f64::NAN),
            dist,
            progress,
        });
    }

    /// Sampling tick(s) due at `now`.
    pub fn handle_timeout(&mut self, now: f64) {
        while let Some(&(at, ctrl, sent)) = self.held.front().filter(|h| h.0 <= now) {
            self.held.pop_front();
            if self.finished.is_some() {
                self.held.clear();
            } else if ctrl.echo_sample_seq <= self.applied_sample_seq {
                self.counters.drops.count("superseded");
            } else {
                self.advance_to(at);
                self.apply(at, at, &ctrl, sent);
            }
        }
        if self.finished.is_some() || now < self.next_tick {
            return;
        }
        self.advance_to(now);
        let pose = self.robot.pose();
        // One closest-point search per tick (for J1 and the progress), from the last one.
        let nearest = self.path.nearest_from(pose.x, pose.y, self.progress_hint);
        self.progress_hint = nearest.d;
        let dist = self.costs.handle_distance(now, nearest.distance);
        self.push_row(now, dist, nearest.d);
        // The next tick is the first multiple of T strictly after now.
        let mut k = ((now / self.cfg.period).floor() as u64).max(self.tick_index) + 1;
        while k as f64 * self.cfg.period <= now {
            k += 1;
        }
        self.tick_index = k;
        self.next_tick = k as f64 * self.cfg.period;

        if self.path.at_goal(pose.x, pose.y, self.cfg.goal_radius) {
            self.finish(now, true, FinishReason::Goal);
            return;
        }
        if now >= self.cfg.max_time {
            self.finish(now, false, FinishReason::Timeout);
            return;
        }
        if now - self.last_applied_at > self.cfg.watchdog
            && (self.robot.command() != Command::STOP || self.plan.is_some())
        {
            self.plan = None;
            self.robot.set_command(self.t, Command::STOP);
            self.counters.watchdog_stops += 1;
        }
        self.check_fault();
        if self.plan.is_some() && !self.faulted {
            let cmd = self.plan_command(now);
            self.robot.set_command(self.t, cmd);
        }
        if self.samples_at(now) {
            if self.outstanding.is_some() && self.cfg.loop_mode == LoopMode::StopAndWait {
                self.counters.resends += 1;
            }
            self.send_sample(now);
        }
    }

    /// Hold a faulted robot stopped; count each onset of a fault by its reason.
    fn check_fault(&mut self) {
        let Some(why) = self.robot.fault() else {
            self.faulted = false;
            return;
        };
        if !self.faulted {
            self.faulted = true;
            self.counters.robot_stops.count(why);
        }
        if self.robot.command() != Command::STOP {
            self.robot.set_command(self.t, Command::STOP);
        }
    }

    fn send_sample(&mut self, now: f64) {
        let pose = self.robot.measure();
        // Dated by the reading's instant when the robot's report is older than `now`.
        let at = self.robot.reading_time().map_or(now, |r| r.min(now));
        let sample_seq = self.next_sample_seq;
        self.next_sample_seq += 1;
        let time_ns = secs_to_ns(at);
        let (rtt_sample_seq, last_rtt_s) = self.last_rtt.unwrap_or((0, 0.0));
        let packet = Packet::Sensor(SensorPacket {
            header: self.header(secs_to_ns(now)),
            sample_seq,
            sample_time_ns: time_ns,
            pose,
            applied_sample_seq: self.applied_sample_seq,
            applied: self.robot.command(),
            wheel_speeds: self.robot.wheel_speeds(),
            rtt_sample_seq,
            last_rtt_s,
        });
        let mut buf = Vec::with_capacity(wire::MAX_DATAGRAM);
        wire::encode(&packet, &mut buf);
        if let Some((key, _)) = &self.auth {
            proto::auth::seal_with_cookie(key, self.cookie.as_ref(), &mut buf);
        }
        self.tx.push_back(buf);
        let sent = Sent {
            sample_seq,
            t: at,
            time_ns,
        };
        if self.sent.len() == self.sent_window {
            self.sent.pop_front();
        }
        self.sent.push_back(sent);
        if self.cfg.loop_mode == LoopMode::StopAndWait {
            self.outstanding = Some(sent);
        }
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
        self.counters.datagrams += 1;
        let taken = self.take_datagram(now, bytes);
        self.counters.accepted += u64::from(taken);
        taken
    }

    fn take_datagram(&mut self, now: f64, bytes: &[u8]) -> bool {
        self.advance_to(now);
        let key = self.auth.as_ref().map(|(k, _)| &**k);
        if proto::cookie::is_reply(bytes) {
            let (id, epoch, last) = (self.cfg.plant_id, self.cfg.epoch, self.next_sample_seq - 1);
            return match proto::cookie::plant_accept(key, bytes, id, epoch, last) {
                Ok(c) => {
                    // The sample it answers is sent again, with the cookie, at the next tick.
                    self.cookie = Some(c);
                    self.outstanding = None;
                    self.counters.cookies += 1;
                    false
                }
                Err(reason) => self.drop(reason),
            };
        }
        let (ctrl, plan) = match proto::auth::decode(key, bytes) {
            Ok(Packet::Control(c)) => (c, None),
            Ok(Packet::Reference(r)) => (
                r.answer,
                (self.cfg.mode == PlantMode::TrackPlans).then_some(r.plan),
            ),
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
            // Periodic: an answer to an older sample than the one applied, overtaken.
            let periodic = self.cfg.loop_mode == LoopMode::Periodic;
            let overtaken = periodic && ctrl.echo_sample_seq < self.applied_sample_seq;
            return self.drop(if overtaken { "superseded" } else { "stale" });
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
        self.cookie = None;
        // Apply at the arrival instant, or at the session's clock if that is later (an
        // arrival instant from a clock conversion may precede it by microseconds): the
        // command lands there and the RTT ends there, so it is never negative.
        let landed = now.max(self.t);
        if let PlantMode::Hold { delay } = self.cfg.mode {
            if let Some(taken) = self.buffer(delay, landed, ctrl, sent) {
                return taken;
            }
        }
        self.plan = plan.map(|plan| PlanTracker {
            anchor: sent.t,
            plan,
        });
        self.apply(now, landed, &ctrl, sent);
        true
    }

    /// The playout buffer (`PlantMode::Hold`) takes `ctrl`, the answer to `sent` that
    /// arrived at `landed`: held to `delay` after its sample (`Some(true)`), refused as
    /// stale (`Some(false)`), or, later than the buffer's delay, left to be applied on
    /// arrival over any older held one (`None`).
    fn buffer(
        &mut self,
        delay: f64,
        landed: f64,
        ctrl: wire::ControlPacket,
        sent: Sent,
    ) -> Option<bool> {
        if self
            .held
            .back()
            .is_some_and(|h| h.1.echo_sample_seq >= ctrl.echo_sample_seq)
        {
            return Some(self.drop("stale"));
        }
        if landed < sent.t + delay {
            // Held until `delay` after its sample; the answer is in, so a stop-and-wait
            // plant samples again at its next tick.
            if self.held.len() == self.sent_window {
                self.held.pop_front();
                self.counters.drops.count("superseded");
            }
            self.held.push_back((sent.t + delay, ctrl, sent));
            if self.outstanding.map(|o| o.sample_seq) == Some(sent.sample_seq) {
                self.outstanding = None;
            }
            return Some(true);
        }
        for _ in 0..self.held.len() {
            self.counters.drops.count("superseded");
        }
        self.held.clear();
        None
    }

    /// The command of the plan at `t` from the robot's pose; past its end STOP, the plan
    /// dropped and counted.
    fn plan_command(&mut self, t: f64) -> Command {
        let Some(p) = &self.plan else {
            return Command::STOP;
        };
        match p.command(t, self.robot.odometry()) {
            Some(cmd) => cmd,
            None => {
                self.plan = None;
                self.counters.plan_ends += 1;
                Command::STOP
            }
        }
    }

    /// The plan [`PlantSession`] tracks, if any: the sample instant it is anchored on and
    /// the plan.
    pub fn plan(&self) -> Option<(f64, &Plan)> {
        self.plan.as_ref().map(|p| (p.anchor, &p.plan))
    }

    /// Apply `ctrl`, the answer to `sent`, at `landed` (handed in at `now`); with a plan
    /// (set by the caller), the plan's command at `landed`.
    fn apply(&mut self, now: f64, landed: f64, ctrl: &wire::ControlPacket, sent: Sent) {
        // A faulted robot is held stopped; the command still answers its sample.
        let cmd = match self.robot.fault() {
            Some(_) => Command::STOP,
            None if self.plan.is_some() => self.plan_command(landed),
            None => ctrl.cmd,
        };
        self.robot.set_command(landed, cmd);
        self.applied_sample_seq = ctrl.echo_sample_seq;
        self.last_applied_at = landed;
        self.counters.commands_applied += 1;
        let rtt = landed - sent.t;
        self.last_rtt = Some((sent.sample_seq, rtt));
        self.counters.rtt.push(rtt);
        self.rtt.update(rtt);
        if self.outstanding.map(|o| o.sample_seq) == Some(sent.sample_seq) {
            self.outstanding = None;
        }
        if ctrl.flags & FLAG_DONE != 0 {
            let pose = self.robot.pose();
            let near = self
                .path
                .at_goal(pose.x, pose.y, 2.0 * self.cfg.goal_radius);
            self.finish(now, near, FinishReason::ControllerDone);
        }
    }

    /// Count a datagram the caller rejected before it reached the session (e.g. wrong
    /// source).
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
        self.plan = None;
        self.robot.set_command(self.t, Command::STOP);
        self.finished = Some(Finish {
            reached_goal,
            t: now,
            why,
        });
        self.settle();
    }

    /// After the run: let the stopped robot come to rest (at most [`SETTLE_MAX`] s), a row
    /// every period, so the log ends with the robot at rest and the summary can report how
    /// far it coasted. Only a robot that can coast ahead of the clock does
    /// ([`Robot::coast_to`]). Costs are not accumulated here.
    fn settle(&mut self) {
        let start = self.robot.pose();
        let t_end = self.t + SETTLE_MAX;
        while self.t < t_end && !self.robot.at_rest() {
            let t = self.t + self.cfg.period;
            if !self.robot.coast_to(t) {
                break;
            }
            self.t = t;
            let pose = self.robot.pose();
            let nearest = self.path.nearest_from(pose.x, pose.y, self.progress_hint);
            self.progress_hint = nearest.d;
            self.push_row(t, nearest.distance, nearest.d);
        }
        let end = self.robot.pose();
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
            datagrams: self.counters.datagrams,
            accepted: self.counters.accepted,
            cookies: self.counters.cookies,
            watchdog_stops: self.counters.watchdog_stops,
            plan_ends: self.counters.plan_ends,
            robot_stops: self.counters.robot_stops.clone(),
            pose_source: self.robot.pose_source().to_string(),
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
            final_pose: self.robot.pose(),
            coast_m: self.coast,
            middleware: String::new(),
            rtt_model: String::new(),
        }
    }
}
