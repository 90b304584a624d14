//! Reference streaming (`stream`), after the SRPT scheme (Politecnico di Milano, 2022):
//! each reply carries a short timed reference trajectory ([`Plan`], docs/PROTOCOL.md §19)
//! that the plant tracks locally at its own period with Kanayama's law
//! ([`crate::tracker::kanayama`]), so the network sits outside the fast loop.
//!
//! One physics: the plan is the closed loop of the controller's own tracker (a copy of its
//! state, [`Tracker::box_clone`]) on the robot's model ([`crate::ugv`], motor lag included),
//! run at the plant's period. Per sample at plant time `t_s`:
//!
//! 1. **In flight** (`handle_sample`): until the reply lands, the robot tracks the plan it
//!    holds (the one answering the sample's `applied_seq`, kept here). From the state
//!    reconstructed from the sample ([`crate::gsm::predict::reconstruct`], as `gsm+` and
//!    `replay` do) the model runs under the plant's law on that plan, tick by tick, over
//!    the landing delay `tau` (the NTE window's median, as `replay`); those ticks are the
//!    plan's first points, so a plan that lands early or late finds the robot's predicted
//!    motion there. The pose at `tau` is [`Middleware::poll_pose`] (the prediction whose
//!    error the controller measures), and the tracker runs on it, after it has seen the
//!    sample's own pose ([`Middleware::poll_walk`]): a tracker whose reference search
//!    never moves backwards (`crate::tracker::navigation`) must not see the robot jump
//!    beyond its look-ahead between two calls, as it would after a lost sample while the
//!    robot ran on its plan.
//! 2. **Roll-out** (`poll_reference`): from there the tracker's copy runs on the model's
//!    pose every period, the model follows its command, until the horizon
//!    `H = 2 max(window) + HORIZON_MARGIN` (1 s for the max before any RTT): this landing
//!    and the next round trip, each at the worst RTT seen, with margin. Past the goal
//!    (half the arrival radius on the model) the roll-out commands STOP.
//! 3. **Points** every `m` periods from `t_s`, `m` the least that fits `H` in
//!    [`MAX_REFERENCE_POINTS`] points (3 s at 50 ms spacing with 10 ms periods), each the
//!    model's pose and the command applied from it.

use super::registry::Compensator;
use super::{Middleware, MiddlewareSpec, Sample};
use proto::geom::{Command, Pose};
use crate::gsm::predict::reconstruct;
use crate::gsm::{GsmConfig, Nte};
use crate::path::Path;
use crate::plant_core::PlantMode;
use crate::tracker::kanayama::PlanTracker;
use crate::tracker::{Tracker, TrackerOutput};
use crate::ugv::{Ugv, UgvParams};
use proto::wire::bounds::{MAX_PLAN_SPACING_NS, MIN_PLAN_SPACING_NS};
use proto::wire::{Plan, ReferencePoint, MAX_REFERENCE_POINTS};
use std::collections::VecDeque;
use std::sync::Arc;

/// Margin of the horizon over two worst round trips (s).
pub const HORIZON_MARGIN: f64 = 0.2;
/// The worst RTT assumed before any was measured (s): the plant's initial resend timeout.
pub const RTT_BEFORE_ANY: f64 = 1.0;
/// Plans remembered, by the sample they answer, to find the one the robot holds: in the
/// stop-and-wait loop, and in the periodic loop (where every plan of the last round trip
/// is in flight).
const PLANS_KEPT: usize = 8;
const PLANS_KEPT_PERIODIC: usize = 512;

/// `x` rounded up, forgiving rounding errors (`0.3 / 0.01` is 30, not 31).
fn ceil(x: f64) -> f64 {
    (x - 1e-9).ceil()
}

/// The plan being built for the last sample.
struct Building {
    /// The model at the end of the in-flight part, and that step's index.
    ugv: Ugv,
    k: u64,
    /// Points every `m` steps, up to step `last`.
    m: u64,
    last: u64,
    plan: Plan,
    sample: (u64, f64),
}

/// The `stream` middleware (module doc).
pub struct Stream {
    nte: Nte,
    robot: UgvParams,
    period: f64,
    goal_radius: f64,
    sent: VecDeque<(u64, PlanTracker)>,
    kept: usize,
    /// Periodic loop: the plans in flight land, each at its sample plus `tau`, and take
    /// over from the held one in the prediction.
    periodic: bool,
    /// The literal scheme (`srpt`): the plan from the measured state, no prediction
    /// through the plan in flight.
    literal: bool,
    building: Option<Building>,
    /// The last sample's pose, shown to the tracker before the prediction.
    measured: [Pose; 1],
    predicted: Pose,
    cmd: Command,
}

impl Stream {
    pub fn new(config: &GsmConfig, spec: &MiddlewareSpec) -> Self {
        let periodic = spec.loop_mode == crate::plant_core::LoopMode::Periodic;
        let kept = if periodic {
            PLANS_KEPT_PERIODIC
        } else {
            PLANS_KEPT
        };
        Self {
            nte: Nte::new(config.nte_window),
            robot: spec.robot.clone(),
            period: spec.period,
            goal_radius: spec.goal_radius,
            sent: VecDeque::with_capacity(kept),
            kept,
            periodic,
            literal: false,
            building: None,
            measured: [Pose::default()],
            predicted: Pose::default(),
            cmd: Command::STOP,
        }
    }

    /// The literal reference-streaming scheme (`srpt`, [`super::srpt`]).
    pub fn literal(config: &GsmConfig, spec: &MiddlewareSpec) -> Self {
        Self {
            literal: true,
            ..Self::new(config, spec)
        }
    }

    /// The horizon (s) from the sample: [`HORIZON_MARGIN`] over two worst round trips.
    pub fn horizon(&self) -> f64 {
        2.0 * self.nte.max().unwrap_or(RTT_BEFORE_ANY) + HORIZON_MARGIN
    }

    /// The point spacing in periods for a horizon `h` (s), within the wire's bounds.
    fn spacing(&self, h: f64) -> u64 {
        let t = self.period;
        let fit = ceil(h / t / (MAX_REFERENCE_POINTS - 1) as f64);
        let lo = (MIN_PLAN_SPACING_NS as f64 * 1e-9 / t).ceil().max(1.0);
        let hi = (MAX_PLAN_SPACING_NS as f64 * 1e-9 / t).floor().max(1.0);
        fit.clamp(lo, hi) as u64
    }

    /// The plan the robot holds at a sample whose applied command answered `applied_seq`.
    fn held(&self, applied_seq: u64) -> Option<&PlanTracker> {
        self.sent
            .iter()
            .rev()
            .find(|(seq, _)| *seq == applied_seq)
            .map(|(_, p)| p)
    }
}

impl Middleware for Stream {
    fn handle_rtt(&mut self, rtt: f64) {
        self.nte.handle_rtt(rtt);
    }

    fn handle_sample(&mut self, _now: f64, s: &Sample) {
        self.building = None;
        self.measured = [s.pose];
        self.predicted = s.pose;
        let t = self.period;
        if !(s.pose.is_finite() && s.measured.is_finite() && s.applied.is_finite()) {
            return;
        }
        let h = self.horizon();
        let m = self.spacing(h);
        let last = (ceil(h / t / m as f64) as u64).clamp(1, MAX_REFERENCE_POINTS as u64 - 1) * m;
        let tau = self.tau_hat();
        let land = if self.literal {
            0
        } else {
            ((tau / t).round() as u64).min(last)
        };
        let spacing_ns = proto::wire::secs_to_ns(m as f64 * t) as u32;
        let mut plan = Plan::new(0, spacing_ns);
        let mut ugv = reconstruct(&self.robot, s.pose, s.measured);
        let mut held = self.held(s.applied_seq).copied();
        // Periodic: the plans answering later samples, each landing at its sample + tau.
        let mut in_flight = self
            .sent
            .iter()
            .filter(|(seq, _)| self.periodic && *seq > s.applied_seq)
            .map(|(_, p)| *p)
            .peekable();
        for k in 0..land {
            let at = s.t + k as f64 * t;
            while let Some(p) = in_flight.next_if(|p| p.anchor + tau <= at + 1e-9) {
                held = Some(p);
            }
            let cmd = match &held {
                Some(p) => p.command(at, ugv.pose()).unwrap_or(Command::STOP),
                None => s.applied,
            };
            if k % m == 0 {
                plan.push(ReferencePoint::new(ugv.pose(), cmd));
            }
            ugv.set_command(cmd);
            ugv.step(t);
        }
        if !ugv.pose().is_finite() {
            return;
        }
        self.predicted = ugv.pose();
        self.building = Some(Building {
            ugv,
            k: land,
            m,
            last,
            plan,
            sample: (s.seq, s.t),
        });
    }

    fn poll_walk(&self) -> &[Pose] {
        &self.measured
    }

    fn poll_pose(&self) -> Pose {
        self.predicted
    }

    fn handle_tracker(&mut self, out: &TrackerOutput) {
        self.cmd = out.cmd;
    }

    fn poll_command(&mut self) -> Command {
        super::finite_or_stop(self.cmd)
    }

    fn poll_reference(&mut self, tracker: &dyn Tracker, path: &Path) -> Option<Plan> {
        let Building {
            mut ugv,
            k,
            m,
            last,
            mut plan,
            sample,
        } = self.building.take()?;
        let mut tracker = tracker.box_clone();
        let mut cmd = super::finite_or_stop(self.cmd);
        let mut arrived = false;
        for k in k..=last {
            if k % m == 0 {
                plan.push(ReferencePoint::new(ugv.pose(), cmd));
            }
            if k == last {
                break;
            }
            ugv.set_command(cmd);
            ugv.step(self.period);
            let pose = ugv.pose();
            arrived = arrived || path.at_goal(pose.x, pose.y, 0.5 * self.goal_radius);
            cmd = if arrived {
                Command::STOP
            } else {
                super::finite_or_stop(tracker.compute(pose, path).cmd)
            };
        }
        if !plan.points().iter().all(|p| p.pose().is_finite()) {
            return None;
        }
        if self.sent.len() == self.kept {
            self.sent.pop_front();
        }
        let anchored = PlanTracker {
            anchor: sample.1,
            plan,
        };
        self.sent.push_back((sample.0, anchored));
        Some(plan)
    }

    fn tau_hat(&self) -> f64 {
        self.nte.median().unwrap_or(0.0)
    }

    fn predicts(&self) -> bool {
        !self.literal
    }
}

pub const DESCRIPTOR: Compensator = Compensator {
    name: "stream",
    help: "reference streaming: a timed plan, predicted through the plan in flight, that the plant tracks locally",
    build: |spec: &MiddlewareSpec, gsm: &GsmConfig, _: &Arc<Path>| -> Box<dyn Middleware> {
        Box::new(Stream::new(gsm, spec))
    },
    plant_mode: |_: &MiddlewareSpec| PlantMode::TrackPlans,
    predicts: true,
    gsm_preset: "none",
    arena: true,
    holds: false,
};
