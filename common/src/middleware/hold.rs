//! A reference, not a compensator (`hold`): no delay compensation, and the tracker's
//! command is refreshed only once per `interval` (`controller.playout_delay`), held in
//! between. On a network without delay it shows what one command per round trip costs
//! by itself (the arena's "zero delay, one command per mean RTT" row, docs/ARENA.md).

use super::none::NoCompensation;
use super::registry::{applies_on_arrival, Compensator};
use super::MiddlewareSpec;
use super::{Middleware, Sample};
use proto::geom::{Command, Pose};
use crate::gsm::GsmConfig;
use crate::path::Path;
use crate::tracker::TrackerOutput;
use std::sync::Arc;

pub struct Hold {
    base: NoCompensation,
    interval: f64,
    last: Option<f64>,
}

impl Hold {
    pub fn new(config: &GsmConfig, interval: f64) -> Self {
        Self {
            base: NoCompensation::new(config),
            interval,
            last: None,
        }
    }
}

impl Middleware for Hold {
    fn handle_rtt(&mut self, rtt: f64) {
        self.base.handle_rtt(rtt);
    }
    fn handle_sample(&mut self, now: f64, s: &Sample) {
        self.base.handle_sample(now, s);
    }
    fn poll_pose(&self) -> Pose {
        self.base.poll_pose()
    }
    fn handle_tracker(&mut self, out: &TrackerOutput) {
        // Refresh once `interval` has passed (to a microsecond: ticks are not exact).
        let now = self.base.now;
        if self.last.is_none_or(|t| now - t >= self.interval - 1e-6) {
            self.base.cmd = out.cmd;
            self.last = Some(now);
        }
    }
    fn poll_command(&mut self) -> Command {
        self.base.poll_command()
    }
    fn tau_hat(&self) -> f64 {
        self.base.tau_hat()
    }
}

pub const DESCRIPTOR: Compensator = Compensator {
    name: "hold",
    help: "a reference: no compensation, one command per --playout-delay",
    build: |spec: &MiddlewareSpec, gsm: &GsmConfig, _: &Arc<Path>| -> Box<dyn Middleware> {
        Box::new(Hold::new(gsm, spec.playout_delay))
    },
    plant_mode: applies_on_arrival,
    predicts: false,
    gsm_preset: "none",
    arena: false,
    holds: true,
};
