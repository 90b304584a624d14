//! The controller's middleware seam: what sits between the network and an unmodified path
//! tracker ([`Middleware`]), one file per compensator, chosen by name
//! in the registry ([`registry`]: [`MiddlewareKind`], `--middleware NAME`,
//! `controller.middleware`).
//!
//! No I/O and no clock. Call order, per sensor sample of a session (`controller_core`):
//!
//! 1. `handle_rtt(rtt)` when the sample reports an RTT not seen before;
//! 2. `handle_sample(now, &sample)`;
//! 3. `poll_pose()`: the pose the tracker runs on (a prediction, or the measured pose);
//!    before it the tracker is shown each pose of `poll_walk()` (`stream`: the sample's
//!    pose; empty for the others);
//! 4. the tracker computes its output on that pose; unless the run is done,
//!    `handle_tracker(&out)` then `poll_command()`: the command to send;
//! 5. unless the run is done, `poll_reference(&tracker, &path)`: a plan for the plant to
//!    track locally (`stream` only); with one the reply is a reference packet carrying the
//!    command of step 4 and the plan, else a control packet.
//!
//! | name | file | what it does |
//! |---|---|---|
//! | `gsm`, `gsm+`, `gs`, `fp` | [`gsm`] | the dissertation's GSM and its variants (docs/GSM.md) |
//! | `none` | [`none`] | no compensation |
//! | `speed` | [`speed`] | speed scaling only: at most epsilon travelled per delay |
//! | `replay` | [`replay`] | command-history replay: the robot model run over the delay |
//! | `playout` | [`playout`] | playout buffer (constant delay) and a predictor over it |
//! | `hold` | [`hold`] | reference: no delay compensation, one command per interval |
//! | `stream` | [`stream`] | reference streaming: a timed plan the plant tracks locally |
//! | `srpt` | [`srpt`] | literal reference streaming: the plan from the measured pose |
//!
//! In the periodic loop several commands are in flight at once; the predictors run the
//! robot model through each of them from its predicted landing ([`inflight`]).
//! docs/ARENA.md compares them and shows how to add one.

pub mod inflight;
pub mod registry;

pub use registry::{Compensator, MiddlewareKind};

/// Declares each compensator's module and lists its descriptors in [`REGISTRY`]: adding a
/// compensator is its file and one line here (docs/ARENA.md, "Adding a compensator").
macro_rules! compensators {
    ($($module:ident => [$($descriptor:ident),+],)+) => {
        $(pub mod $module;)+
        /// Every compensator, in the order of the tables (docs/ARENA.md).
        pub const REGISTRY: &[&Compensator] = &[$($(&$module::$descriptor),+),+];
    };
}

compensators! {
    none => [DESCRIPTOR],
    gsm => [GSM, GSM_PLUS, GS, FP],
    speed => [DESCRIPTOR],
    replay => [DESCRIPTOR],
    playout => [DESCRIPTOR],
    hold => [DESCRIPTOR],
    stream => [DESCRIPTOR],
    srpt => [DESCRIPTOR],
}

#[cfg(test)]
mod stream_tests;
#[cfg(test)]
mod tests;

use crate::gsm::GsmConfig;
use crate::path::Path;
use crate::plant_core::LoopMode;
use crate::tracker::{Tracker, TrackerOutput};
use crate::ugv::UgvParams;
use proto::geom::{Command, Pose};
use proto::wire::Plan;
use std::sync::Arc;

/// What a middleware sees of one sensor sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The sample's number and its instant (plant clock, s).
    pub seq: u64,
    pub t: f64,
    /// The sample the command the robot applies answered (0 = none yet).
    pub applied_seq: u64,
    /// The pose the plant measured at its sample instant.
    pub pose: Pose,
    /// The command the robot reports applying (the one it holds until the next lands).
    pub applied: Command,
    /// The body velocity from the reported wheel speeds.
    pub measured: Command,
}

/// A delay compensator between the network and the tracker (call order: module doc).
pub trait Middleware: Send {
    /// One RTT the plant measured (s), each once.
    fn handle_rtt(&mut self, rtt: f64);
    /// A sensor sample arrived at `now` (controller clock, s).
    fn handle_sample(&mut self, now: f64, sample: &Sample);
    /// The pose the tracker should run on for the last sample.
    fn poll_pose(&self) -> Pose;
    /// Poses the stateful tracker should see, in order, before [`Middleware::poll_pose`]
    /// (poses the robot passed through, so its reference search follows the robot).
    /// Empty by default.
    fn poll_walk(&self) -> &[Pose] {
        &[]
    }
    /// The tracker's output on [`Middleware::poll_pose`].
    fn handle_tracker(&mut self, out: &TrackerOutput);
    /// The command to send for the last tracker output (never non-finite).
    fn poll_command(&mut self) -> Command;
    /// A plan for the plant to track locally, built on a copy of the controller's
    /// `tracker` (which has just run on [`Middleware::poll_pose`]) along `path`; `None`
    /// (the default): the reply is a plain command.
    fn poll_reference(&mut self, tracker: &dyn Tracker, path: &Path) -> Option<Plan> {
        let _ = (tracker, path);
        None
    }
    /// The delay the middleware works with (s; 0 before any RTT), for logs.
    fn tau_hat(&self) -> f64;
    /// Whether [`Middleware::poll_pose`] predicts the pose at the instant the command
    /// lands (then the controller measures its prediction error).
    fn predicts(&self) -> bool {
        false
    }
    /// The gain K_new the middleware's scheduler gives a path of `curvature` at its
    /// current delay, for recordings; NaN for a middleware without a gain scheduler.
    fn k_new(&self, curvature: f64) -> f64 {
        let _ = curvature;
        f64::NAN
    }
}

/// Which middleware a controller runs, and what it needs beyond the GSM's settings
/// (`ControllerConfig::gsm`: NTE window, epsilon, K_max, tables, FP source, which the
/// other middlewares share where they need the same quantity).
#[derive(Debug, Clone, PartialEq)]
pub struct MiddlewareSpec {
    pub kind: MiddlewareKind,
    /// The robot's model, for the predictors that run it forward.
    pub robot: UgvParams,
    /// The playout buffer's constant delay (s), also `hold`'s command interval.
    pub playout_delay: f64,
    /// The plant's sampling period (s) and arrival radius (m), for the model roll-outs of
    /// `stream`.
    pub period: f64,
    pub goal_radius: f64,
    /// The loop the plant runs (the predictors' commands in flight depend on it).
    pub loop_mode: LoopMode,
    /// `speed`'s distance per delay (m).
    pub speed_tolerance: f64,
    /// A middleware from outside the registry (the Python package's), built per session
    /// in place of `kind`'s.
    pub custom: Option<CustomMiddleware>,
}

/// The constructor of a middleware from outside the registry, per session.
pub type BuildMiddleware =
    dyn Fn(&MiddlewareSpec, &GsmConfig, &Arc<Path>) -> Box<dyn Middleware> + Send + Sync;

/// A middleware from outside the registry: its name (for summaries), its constructor and
/// what the plant must do with its replies.
#[derive(Clone)]
pub struct CustomMiddleware {
    pub name: String,
    pub build: Arc<BuildMiddleware>,
    pub plant_mode: crate::plant_core::PlantMode,
}

impl std::fmt::Debug for CustomMiddleware {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CustomMiddleware({})", self.name)
    }
}

impl PartialEq for CustomMiddleware {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name && Arc::ptr_eq(&self.build, &other.build)
    }
}

impl MiddlewareSpec {
    /// `kind` with Ana2 and the default playout delay.
    pub fn new(kind: MiddlewareKind) -> Self {
        Self {
            kind,
            robot: UgvParams::ana2(),
            playout_delay: DEFAULT_PLAYOUT_DELAY,
            period: 0.010,
            goal_radius: 0.05,
            loop_mode: LoopMode::StopAndWait,
            speed_tolerance: speed::TOLERANCE,
            custom: None,
        }
    }

    /// A new middleware for one session on `path`, with the GSM settings `gsm`.
    pub fn build(&self, gsm: &GsmConfig, path: &Arc<Path>) -> Box<dyn Middleware> {
        match &self.custom {
            Some(c) => (c.build)(self, gsm, path),
            None => (self.kind.descriptor().build)(self, gsm, path),
        }
    }

    /// What the plant must do with this middleware's replies.
    pub fn plant_mode(&self) -> crate::plant_core::PlantMode {
        match &self.custom {
            Some(c) => c.plant_mode,
            None => (self.kind.descriptor().plant_mode)(self),
        }
    }
}

/// Default playout delay (s): the builtin iSpace law's 99th percentile (its histogram's
/// inverse CDF, 271.5 ms), rounded up to the millisecond: the 272 ms the arena computes
/// from 200 000 draws of the law (docs/ARENA.md).
pub const DEFAULT_PLAYOUT_DELAY: f64 = 0.272;

/// `cmd` if finite, else STOP.
pub fn finite_or_stop(cmd: Command) -> Command {
    if cmd.is_finite() {
        cmd
    } else {
        Command::STOP
    }
}
