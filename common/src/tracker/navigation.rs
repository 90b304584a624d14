//! Reference-point navigation shared by the trackers (QC step 1, `docs/TRACKERS.md`).
//!
//! Rule: starting from the previous reference arc length `d_prev` (0 after a reset), if
//! `P(d_prev)` is within the look-ahead distance `d0` of the robot, follow the path forward
//! and take the first point where it leaves the circle of radius `d0` around the robot:
//! that point is at Euclidean distance exactly `d0`. If the path stays inside the circle
//! up to its end (the robot is within `d0` of the end), the reference is the end point.
//! If `P(d_prev)` is outside the circle (the robot wandered off, fell behind, or `d0`
//! shrank), there is no forward point to take: the previous reference is kept. The
//! reference therefore never moves backwards.

use crate::path::Path;
use proto::geom::Pose;

/// Stateful reference-point search: remembers the previous reference arc length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Navigator {
    d_ref: f64,
    held: bool,
}

impl Navigator {
    pub fn new() -> Self {
        Self::default()
    }

    /// Back to the start of the path.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Current reference arc length (m).
    pub fn reference_d(&self) -> f64 {
        self.d_ref
    }

    /// True when the last update kept the previous reference (no forward point at `d0`).
    pub fn held(&self) -> bool {
        self.held
    }

    /// Update the reference for a robot at `pose` with look-ahead `d0` (m); returns the
    /// reference arc length and point. Non-finite input keeps the previous reference.
    pub fn update(&mut self, pose: Pose, path: &Path, d0: f64) -> (f64, [f64; 2]) {
        // A different (shorter) path than last time: stay within it.
        self.d_ref = self.d_ref.min(path.length());
        match path.circle_exit(self.d_ref, pose.x, pose.y, d0) {
            Some(d) => {
                self.d_ref = d.max(self.d_ref);
                self.held = false;
            }
            None => self.held = true,
        }
        (self.d_ref, path.point(self.d_ref))
    }
}
