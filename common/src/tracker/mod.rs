//! Path trackers: Quadratic Curve (dissertation Appendix B), Pure Pursuit and Vector
//! Pursuit (`docs/TRACKERS.md`).
//!
//! All share one reference-point search ([`navigation`]): the reference is the point of
//! the path at Euclidean distance `d0` from the robot, searched forward from the previous
//! reference, never moving backwards (details in [`navigation::Navigator`]).
//!
//! Frames and signs: the error `(e_x, e_y)` is the reference point in the robot frame
//! (`e_x` ahead, `e_y` to the left), so a positive curvature / `omega_ref` turns left.
//!
//! Users: `controller_core` (through [`Tracker`]) and the GSM, which rescales a
//! [`TrackerOutput`].

pub mod kanayama;
pub mod navigation;
mod pp;
mod qc;
mod vp;

#[cfg(test)]
mod sim_tests;

pub use pp::{PpParams, PurePursuit};
pub use qc::{parabola_a, QcParams, QuadraticCurve, A_MAX};
pub use vp::{vp_curvature, VectorPursuit, VpParams, KAPPA_MAX};

use crate::path::Path;
use proto::geom::{Command, Pose};

/// What a tracker decided for one feedback pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerOutput {
    /// `u = [v_ref, omega_ref]`.
    pub cmd: Command,
    /// Commanded trajectory curvature `kappa_UGV = omega_ref / v_ref` (1/m, signed).
    pub curvature: f64,
    /// The reference point chosen on the path, and its arc length.
    pub reference: [f64; 2],
    pub reference_d: f64,
}

impl TrackerOutput {
    /// Stop, keeping the reference at arc length `d` (bad input: state untouched).
    pub fn stop_at(path: &Path, d: f64) -> Self {
        TrackerOutput {
            cmd: Command::STOP,
            curvature: 0.0,
            reference: path.point(d),
            reference_d: d,
        }
    }

    /// Drive at constant `speed` along `curvature` (PP and VP).
    pub fn constant_speed(
        speed: f64,
        curvature: f64,
        reference: [f64; 2],
        reference_d: f64,
    ) -> Self {
        TrackerOutput {
            cmd: Command::new(speed, speed * curvature),
            curvature,
            reference,
            reference_d,
        }
    }
}

/// A geometric path tracker. `compute` is called once per feedback sample.
pub trait Tracker: Send {
    fn compute(&mut self, pose: Pose, path: &Path) -> TrackerOutput;
    /// A copy with the same state, to roll the closed loop forward on a model without
    /// disturbing this one (the `stream` middleware).
    fn box_clone(&self) -> Box<dyn Tracker>;
    /// Forget all state (new session).
    fn reset(&mut self);
    fn name(&self) -> &'static str;
}

/// The reference point `(x_ref, y_ref)` in the robot frame: QC's `(e_x, e_y)` (step 2).
pub fn robot_frame_error(pose: Pose, reference: [f64; 2]) -> (f64, f64) {
    let (dx, dy) = (reference[0] - pose.x, reference[1] - pose.y);
    let (s, c) = pose.phi.sin_cos();
    (c * dx + s * dy, -s * dx + c * dy)
}
