//! No compensation (`none`): the tracker runs on the measured pose and its command goes
//! out as it is. The NTE still runs, for the logged delay estimate only. [`NoCompensation`]
//! is also the base of the middlewares that only shape the command (`speed`, `hold`).

use super::registry::{applies_on_arrival, Compensator};
use super::MiddlewareSpec;
use super::{Middleware, Sample};
use proto::geom::{Command, Pose};
use crate::gsm::{GsmConfig, Nte};
use crate::path::Path;
use crate::tracker::TrackerOutput;
use std::sync::Arc;

pub struct NoCompensation {
    pub nte: Nte,
    /// The last sample's measured pose and arrival instant.
    pub pose: Pose,
    pub now: f64,
    pub cmd: Command,
}

impl NoCompensation {
    pub fn new(config: &GsmConfig) -> Self {
        Self {
            nte: Nte::new(config.nte_window),
            pose: Pose::default(),
            now: 0.0,
            cmd: Command::STOP,
        }
    }
}

impl Middleware for NoCompensation {
    fn handle_rtt(&mut self, rtt: f64) {
        self.nte.handle_rtt(rtt);
    }
    fn handle_sample(&mut self, now: f64, s: &Sample) {
        (self.pose, self.now) = (s.pose, now);
    }
    fn poll_pose(&self) -> Pose {
        self.pose
    }
    fn handle_tracker(&mut self, out: &TrackerOutput) {
        self.cmd = out.cmd;
    }
    fn poll_command(&mut self) -> Command {
        super::finite_or_stop(self.cmd)
    }
    fn tau_hat(&self) -> f64 {
        self.nte.estimate().unwrap_or(0.0)
    }
}

pub const DESCRIPTOR: Compensator = Compensator {
    name: "none",
    help: "no compensation: the tracker runs on the measured pose",
    build: |_: &MiddlewareSpec, gsm: &GsmConfig, _: &Arc<Path>| -> Box<dyn Middleware> {
        Box::new(NoCompensation::new(gsm))
    },
    plant_mode: applies_on_arrival,
    predicts: false,
    gsm_preset: "none",
    arena: true,
    holds: false,
};
