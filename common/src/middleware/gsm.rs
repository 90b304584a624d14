//! The dissertation's Gain Scheduler Middleware (`gsm`) and its variants behind the
//! [`Middleware`] seam: `gs` (NTE + GS), `fp` (NTE + FP) and `gsm+` (the model-based FP
//! and the look-ahead GS). They are presets of one [`Gsm`] (`crate::gsm`, docs/GSM.md);
//! this adapter only fixes the call order.

use super::registry::{applies_on_arrival, Compensator};
use super::MiddlewareSpec;
use super::{Middleware, Sample};
use proto::geom::{Command, Pose};
use crate::gsm::{Gsm, GsmConfig};
use crate::path::Path;
use crate::tracker::TrackerOutput;
use std::sync::Arc;

/// NTE, FP and GS as the preset switches them.
pub struct GsmMiddleware {
    gsm: Gsm,
    path: Arc<Path>,
    predicted: Pose,
    cmd: Command,
}

impl GsmMiddleware {
    pub fn new(config: &GsmConfig, path: &Arc<Path>) -> Self {
        Self {
            gsm: Gsm::new(config.clone()),
            path: path.clone(),
            predicted: Pose::default(),
            cmd: Command::STOP,
        }
    }
}

impl Middleware for GsmMiddleware {
    fn handle_rtt(&mut self, rtt: f64) {
        self.gsm.handle_rtt(rtt);
    }
    fn handle_sample(&mut self, _now: f64, s: &Sample) {
        self.predicted = self.gsm.preprocess(s.pose, s.applied, s.measured);
    }
    fn poll_pose(&self) -> Pose {
        self.predicted
    }
    fn handle_tracker(&mut self, out: &TrackerOutput) {
        self.cmd = self.gsm.schedule_on_path(out, &self.path, self.predicted);
    }
    fn poll_command(&mut self) -> Command {
        super::finite_or_stop(self.cmd)
    }
    fn tau_hat(&self) -> f64 {
        self.gsm.tau_hat()
    }
    fn k_new(&self, curvature: f64) -> f64 {
        if self.gsm.config.use_gs {
            self.gsm.k_new(curvature)
        } else {
            f64::NAN
        }
    }
    fn predicts(&self) -> bool {
        self.gsm.config.use_fp
    }
}

fn build(_: &MiddlewareSpec, gsm: &GsmConfig, path: &Arc<Path>) -> Box<dyn Middleware> {
    Box::new(GsmMiddleware::new(gsm, path))
}

/// A GSM preset of this adapter (the preset has the middleware's name).
const fn preset(
    name: &'static str,
    help: &'static str,
    predicts: bool,
    arena: bool,
) -> Compensator {
    Compensator {
        name,
        help,
        build,
        plant_mode: applies_on_arrival,
        predicts,
        gsm_preset: name,
        arena,
        holds: false,
    }
}

pub const GSM: Compensator = preset("gsm", "the dissertation's GSM: NTE, FP and GS", true, true);
pub const GSM_PLUS: Compensator = preset(
    "gsm+",
    "the GSM with the model-based FP (the full robot model over the delay) and the look-ahead GS",
    true,
    true,
);
pub const GS: Compensator = preset("gs", "the GSM's NTE and gain scheduler only", false, false);
pub const FP: Compensator = preset(
    "fp",
    "the GSM's NTE and feedback preprocessor only",
    true,
    false,
);
