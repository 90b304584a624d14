//! The Pure Pursuit (PP) tracker (Amidi/Coulter): fixed look-ahead `d0`, constant forward
//! speed, curvature `2 e_y / d0^2` (`docs/TRACKERS.md`), with the same reference-point
//! navigation as QC. The curvature equals the geometric `2 e_y / (e_x^2 + e_y^2)` whenever
//! the reference lies on the look-ahead circle (every step except when the reference is
//! held or is the path's end point); using `d0^2` keeps it bounded near the end.
//! A non-finite pose or non-positive `d0` gives a stop command.

use super::navigation::Navigator;
use super::{robot_frame_error, Tracker, TrackerOutput};
use crate::path::Path;
use proto::geom::Pose;

/// Pure Pursuit parameters: fixed look-ahead `d0` (m) and constant speed (m/s).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpParams {
    pub d0: f64,
    pub speed: f64,
}

/// The Pure Pursuit tracker.
#[derive(Debug, Clone)]
pub struct PurePursuit {
    pub params: PpParams,
    nav: Navigator,
}

impl PurePursuit {
    pub fn new(params: PpParams) -> Self {
        Self {
            params,
            nav: Navigator::new(),
        }
    }
}

impl Tracker for PurePursuit {
    fn box_clone(&self) -> Box<dyn Tracker> {
        Box::new(self.clone())
    }
    fn compute(&mut self, pose: Pose, path: &Path) -> TrackerOutput {
        let PpParams { d0, speed } = self.params;
        if !pose.is_finite() || !d0.is_finite() || d0 <= 0.0 || !speed.is_finite() {
            return TrackerOutput::stop_at(path, self.nav.reference_d());
        }
        let (reference_d, reference) = self.nav.update(pose, path, d0);
        let (_, e_y) = robot_frame_error(pose, reference);
        let curvature = 2.0 * e_y / (d0 * d0);
        TrackerOutput::constant_speed(speed, curvature, reference, reference_d)
    }

    fn reset(&mut self) {
        self.nav.reset();
    }

    fn name(&self) -> &'static str {
        "pp"
    }
}
