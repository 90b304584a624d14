//! The Quadratic Curve (QC) tracker, dissertation Appendix B (`docs/TRACKERS.md`).
//!
//! Per feedback pose: look-ahead `d0 = d_max / (1 + beta |A_prev|)`, clamped `>= d_min`;
//! reference point by [`Navigator`]; robot-frame error `(e_x, e_y)`; parabola
//! `A = sgn(e_x) e_y / e_x^2`; command `K = sgn(e_x) alpha / (1 + |A|)`, `v_ref = K`,
//! `omega_ref = 2 A K`; trajectory curvature `2 A` (1/m).
//!
//! Guards (never NaN/inf): `sgn(0) = +1`; `|A|` is clamped to [`A_MAX`] (when the reference
//! is beside the robot, `e_x -> 0`, the command becomes a turn on the spot,
//! `v -> 0`, `omega -> 2 alpha sgn(e_y)`); when the robot sits on the reference
//! (`e_x = e_y = 0`) `A = 0` (drive straight at `alpha`). A non-finite pose gives a stop
//! command and leaves the state unchanged.

use super::navigation::Navigator;
use super::{robot_frame_error, Tracker, TrackerOutput};
use crate::path::Path;
use proto::geom::{Command, Pose};

/// Bound on `|A|` (1/m): curvature at most `2 A_MAX`, radius at least 50 micrometres.
pub const A_MAX: f64 = 1.0e4;

/// QC parameters: speed gain `alpha` and look-ahead law `d0 = d_max / (1 + beta |A|)`,
/// `d0 >= d_min`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QcParams {
    pub alpha: f64,
    pub d_max: f64,
    pub d_min: f64,
    pub beta: f64,
}

impl QcParams {
    /// Chapter V values: alpha 0.45 m/s, d_max 0.2473 m, d_min 0.0771 m, beta 0.7509.
    pub fn chapter5() -> Self {
        Self {
            alpha: 0.45,
            d_max: 0.2473,
            d_min: 0.0771,
            beta: 0.7509,
        }
    }

    /// Chapter IV: same look-ahead, alpha 0.156 m/s.
    pub fn chapter4() -> Self {
        Self {
            alpha: 0.156,
            ..Self::chapter5()
        }
    }

    /// Look-ahead distance for the previous step's `A` (m).
    pub fn look_ahead(&self, a_prev: f64) -> f64 {
        (self.d_max / (1.0 + self.beta * a_prev.abs())).max(self.d_min)
    }
}

/// `sgn` with `sgn(0) = +1`.
fn sgn(v: f64) -> f64 {
    if v < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// The parabola coefficient `A = sgn(e_x) e_y / e_x^2`, with `|A| <= A_MAX` and
/// `A = 0` when `e_y = 0`.
pub fn parabola_a(e_x: f64, e_y: f64) -> f64 {
    if e_y == 0.0 {
        return 0.0;
    }
    let ex2 = e_x * e_x;
    let mag = if e_y.abs() >= A_MAX * ex2 {
        A_MAX
    } else {
        e_y.abs() / ex2
    };
    sgn(e_x) * e_y.signum() * mag
}

/// The Quadratic Curve tracker.
#[derive(Debug, Clone)]
pub struct QuadraticCurve {
    pub params: QcParams,
    nav: Navigator,
    a_prev: f64,
}

impl QuadraticCurve {
    pub fn new(params: QcParams) -> Self {
        Self {
            params,
            nav: Navigator::new(),
            a_prev: 0.0,
        }
    }

    /// `A` of the last step (1/m), which sets the next look-ahead.
    pub fn last_a(&self) -> f64 {
        self.a_prev
    }

    /// The reference-point search state.
    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }
}

impl Tracker for QuadraticCurve {
    fn box_clone(&self) -> Box<dyn Tracker> {
        Box::new(self.clone())
    }
    fn compute(&mut self, pose: Pose, path: &Path) -> TrackerOutput {
        if !pose.is_finite() {
            return TrackerOutput::stop_at(path, self.nav.reference_d());
        }
        let p = &self.params;
        let d0 = p.look_ahead(self.a_prev);
        let (reference_d, reference) = self.nav.update(pose, path, d0);
        let (e_x, e_y) = robot_frame_error(pose, reference);
        let a = parabola_a(e_x, e_y);
        let k = sgn(e_x) * p.alpha / (1.0 + a.abs());
        self.a_prev = a;
        TrackerOutput {
            cmd: Command::new(k, 2.0 * a * k),
            curvature: 2.0 * a,
            reference,
            reference_d,
        }
    }

    fn reset(&mut self) {
        self.nav.reset();
        self.a_prev = 0.0;
    }

    fn name(&self) -> &'static str {
        "qc"
    }
}
