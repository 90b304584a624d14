//! Command-history replay (`replay`), the delay compensation of Nav2's MPPI controller:
//! predict the pose at the instant the next command lands by running the robot model,
//! motor lag included, forward through the commands in flight, and run the unmodified
//! tracker on that prediction (no speed scaling).
//!
//! In the stop-and-wait loop (docs/PROTOCOL.md) the sample leaves the plant after the
//! previous command has landed, so the only command in flight until the next one lands is
//! the one the robot reports holding: the replay is exactly the model-based FP of `gsm+`
//! (`crate::gsm::predict`, one copy), here without the GS. In the periodic loop the
//! commands answering the samples after the applied one are in flight too, and the model
//! runs through each from its predicted landing (its sample instant plus the horizon,
//! [`super::inflight`]). The horizon is the median of the NTE's window (the landing
//! delay's best estimate in absolute error), or a fixed delay (the playout buffer's
//! predictor, [`super::playout`], whose commands land exactly then).

use super::inflight::{predict_through, InFlight};
use super::registry::{applies_on_arrival, Compensator};
use super::{Middleware, MiddlewareSpec, Sample};
use proto::geom::{Command, Pose};
use crate::gsm::predict::model_predict;
use crate::gsm::{GsmConfig, Nte};
use crate::path::Path;
use crate::plant_core::LoopMode;
use crate::tracker::TrackerOutput;
use crate::ugv::UgvParams;
use std::sync::Arc;

/// The robot model run over a horizon, the tracker's command unmodified.
pub struct Replay {
    nte: Nte,
    /// A fixed horizon (s) instead of the NTE's median.
    fixed: Option<f64>,
    robot: UgvParams,
    /// The commands in flight (`None` for the stop-and-wait replay, which has none).
    in_flight: Option<InFlight>,
    /// The last sample's number and instant.
    sample: (u64, f64),
    predicted: Pose,
    cmd: Command,
}

impl Replay {
    /// Over the median measured RTT, in `spec`'s loop.
    pub fn new(config: &GsmConfig, spec: &MiddlewareSpec) -> Self {
        Self::with_horizon(config, spec, None)
    }

    /// Over `fixed` seconds if given, else the median measured RTT, in `spec`'s loop.
    pub fn with_horizon(config: &GsmConfig, spec: &MiddlewareSpec, fixed: Option<f64>) -> Self {
        Self {
            nte: Nte::new(config.nte_window),
            fixed,
            robot: spec.robot.clone(),
            // In flight: every command of the periodic loop; in the stop-and-wait loop the
            // commands the playout buffer holds (answered, not yet applied).
            in_flight: (spec.loop_mode == LoopMode::Periodic || fixed.is_some())
                .then(InFlight::new),
            sample: (0, 0.0),
            predicted: Pose::default(),
            cmd: Command::STOP,
        }
    }
}

impl Middleware for Replay {
    fn handle_rtt(&mut self, rtt: f64) {
        self.nte.handle_rtt(rtt);
    }
    fn handle_sample(&mut self, _now: f64, s: &Sample) {
        let tau = self.tau_hat();
        self.sample = (s.seq, s.t);
        self.predicted = match &mut self.in_flight {
            None => model_predict(&self.robot, s.pose, s.measured, s.applied, tau),
            Some(h) => {
                let schedule = h.after(s.applied_seq).map(|c| (c.t - s.t + tau, c.cmd));
                predict_through(&self.robot, s.pose, s.measured, s.applied, schedule, tau)
            }
        };
    }
    fn poll_pose(&self) -> Pose {
        self.predicted
    }
    fn handle_tracker(&mut self, out: &TrackerOutput) {
        self.cmd = out.cmd;
    }
    fn poll_command(&mut self) -> Command {
        let cmd = super::finite_or_stop(self.cmd);
        if let Some(h) = &mut self.in_flight {
            h.handle_sent(self.sample.0, self.sample.1, cmd);
        }
        cmd
    }
    fn tau_hat(&self) -> f64 {
        self.fixed
            .unwrap_or_else(|| self.nte.median().unwrap_or(0.0))
    }
    fn predicts(&self) -> bool {
        true
    }
}

pub const DESCRIPTOR: Compensator = Compensator {
    name: "replay",
    help: "command-history replay: the robot model run through the commands in flight over the median RTT",
    build: |spec: &MiddlewareSpec, gsm: &GsmConfig, _: &Arc<Path>| -> Box<dyn Middleware> {
        Box::new(Replay::new(gsm, spec))
    },
    plant_mode: applies_on_arrival,
    predicts: true,
    gsm_preset: "none",
    arena: true,
    holds: false,
};
