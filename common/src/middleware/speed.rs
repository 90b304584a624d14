//! Speed scaling only (`speed`): slow down with the estimated delay, no prediction. The
//! tracker runs on the measured pose; its speed is capped so that the robot covers at most
//! [`TOLERANCE`] while a command is in flight, `|v| <= TOLERANCE / tau_hat`, keeping the
//! tracker's curvature (`omega = v kappa`). A turn on the spot is capped the same way,
//! `|omega| <= TOLERANCE / tau_hat`. `tau_hat` is the NTE's estimate. This is the GS's
//! law (docs/GSM.md) with the curvature left out; docs/ARENA.md uses this file as its
//! worked example of a new compensator.

use super::none::NoCompensation;
use super::registry::{applies_on_arrival, Compensator};
use super::MiddlewareSpec;
use super::{Middleware, Sample};
use proto::geom::{Command, Pose};
use crate::gsm::GsmConfig;
use crate::path::Path;
use crate::tracker::TrackerOutput;
use std::sync::Arc;

/// Distance (m) the robot may cover per delay: the best of a sweep on the iSpace law
/// (J 2.2 at 0.02 m; 5.2 at 0.01, 2.9 at 0.015, 2.4 at 0.025, 4-7 at 0.03; docs/ARENA.md).
/// Without the curvature, the GS's 0.12 m would not slow the QC tracker down at all.
pub const TOLERANCE: f64 = 0.02;

/// No compensation of the pose; the speed capped.
pub struct SpeedScaling(NoCompensation, f64);

impl SpeedScaling {
    /// At most [`TOLERANCE`] per delay.
    pub fn new(config: &GsmConfig) -> Self {
        Self::with_tolerance(config, TOLERANCE)
    }

    /// At most `tolerance` (m) per delay.
    pub fn with_tolerance(config: &GsmConfig, tolerance: f64) -> Self {
        Self(NoCompensation::new(config), tolerance)
    }
}

impl Middleware for SpeedScaling {
    fn handle_rtt(&mut self, rtt: f64) {
        self.0.handle_rtt(rtt);
    }
    fn handle_sample(&mut self, now: f64, s: &Sample) {
        self.0.handle_sample(now, s);
    }
    fn poll_pose(&self) -> Pose {
        self.0.poll_pose()
    }
    fn handle_tracker(&mut self, out: &TrackerOutput) {
        let (tau, c) = (self.tau_hat(), out.cmd);
        let cap = if tau > 0.0 {
            self.1 / tau
        } else {
            f64::INFINITY
        };
        self.0.cmd = if c.v != 0.0 {
            let v = c.v.signum() * c.v.abs().min(cap);
            Command::new(v, c.omega * (v / c.v))
        } else {
            Command::new(0.0, c.omega.signum() * c.omega.abs().min(cap))
        };
    }
    fn poll_command(&mut self) -> Command {
        self.0.poll_command()
    }
    fn tau_hat(&self) -> f64 {
        self.0.tau_hat()
    }
}

pub const DESCRIPTOR: Compensator = Compensator {
    name: "speed",
    help: "speed scaling only: at most epsilon travelled per estimated delay, no prediction",
    build: |spec: &MiddlewareSpec, gsm: &GsmConfig, _: &Arc<Path>| -> Box<dyn Middleware> {
        Box::new(SpeedScaling::with_tolerance(gsm, spec.speed_tolerance))
    },
    plant_mode: applies_on_arrival,
    predicts: false,
    gsm_preset: "none",
    arena: true,
    holds: false,
};
