//! The Vector Pursuit (VP) tracker (Wit, Crane & Armstrong 2004), Chapter II's third
//! geometric tracker: the reference point of [`Navigator`] (as PP), a fixed look-ahead
//! `d0`, constant forward speed, and a curvature that also uses the path's heading at the
//! reference point. Derivation and symbols: `docs/TRACKERS.md`.
//!
//! In the robot frame (reference at `(e_x, e_y)`, `d = |(e_x, e_y)|`, path heading at the
//! reference minus robot heading `theta_e`):
//! - translation screw: the rotation about PP's centre `(0, 1/kappa_pp)` that carries the
//!   robot to the reference, `kappa_pp = 2 e_y / d0^2`; along it the heading turns by
//!   `phi = 2 atan2(e_y, e_x)` over the arc length `L = d0 alpha / sin(alpha)`,
//!   `alpha = atan2(e_y, e_x)` (`d0`, not `d`: the two differ only when the reference is
//!   held or is the path's end point, where `d0` keeps the term bounded);
//! - rotation screw: a rotation about the robot's own point that removes the residual
//!   heading error `psi = wrap(theta_e - phi)`, `k` times slower than the translation
//!   (`t_rot = k t_trans`);
//! - both centres lie on the robot's axle line (the nonholonomic constraint), so does
//!   their sum's; its centre gives `kappa_vp = kappa_pp + psi / (k L)`.
//!
//! `k = +inf` is Pure Pursuit exactly; `k <= 1` never corrects the position (k = 1 turns
//! the robot to the path heading wherever it is), so `k > 1` is required. Guards: a
//! non-finite pose, `d0 <= 0`, non-finite speed or `k <= 1`/NaN give STOP; a reference on
//! the robot (`d ~ 0`) gives curvature 0; a reference straight behind (`alpha = +-pi`,
//! `L = inf`) gives PP's curvature (0); `|kappa|` is clamped to [`KAPPA_MAX`].

use super::navigation::Navigator;
use super::{robot_frame_error, Tracker, TrackerOutput};
use crate::path::Path;
use proto::geom::{wrap_angle, Pose};

/// Bound on `|kappa_vp|` (1/m): the same as QC's `2 A_MAX`.
pub const KAPPA_MAX: f64 = 2.0 * super::A_MAX;

/// Vector Pursuit parameters: look-ahead `d0` (m), constant speed (m/s) and the gain `k`
/// (ratio of the rotation screw's correction time to the translation screw's; `> 1`,
/// `+inf` = Pure Pursuit).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VpParams {
    pub d0: f64,
    pub speed: f64,
    pub k: f64,
}

impl VpParams {
    /// The default gain of the CLI and the AE tuning.
    pub const DEFAULT_K: f64 = 4.0;

    /// True when `d0 > 0`, the speed is finite and `k > 1` (or `+inf`).
    pub fn is_valid(&self) -> bool {
        self.d0.is_finite() && self.d0 > 0.0 && self.speed.is_finite() && self.k > 1.0
    }
}

/// Arc length from the robot to a point at distance `d` and bearing `alpha` along the
/// circle tangent to the heading (PP's arc): `d alpha / sin(alpha)`; `+inf` behind.
fn arc_length(d: f64, alpha: f64) -> f64 {
    let s = alpha.sin();
    if alpha.abs() < 1e-6 {
        // alpha / sin(alpha) = 1 + alpha^2/6 + ...
        d * (1.0 + alpha * alpha / 6.0)
    } else if s.abs() < 1e-12 {
        f64::INFINITY
    } else {
        d * alpha / s
    }
}

/// VP curvature (1/m) for the reference `(e_x, e_y)` in the robot frame, the heading error
/// `theta_e` (rad) of the path at the reference, look-ahead `d0` and gain `k` (module doc).
/// `k = +inf` returns PP's `2 e_y / d0^2`.
pub fn vp_curvature(e_x: f64, e_y: f64, theta_e: f64, d0: f64, k: f64) -> f64 {
    let d = e_x.hypot(e_y);
    if d < 1e-9 {
        return 0.0;
    }
    let kappa_pp = 2.0 * e_y / (d0 * d0);
    let alpha = e_y.atan2(e_x);
    // On the look-ahead circle (d = d0) this is the arc length to the reference; with d0
    // in place of d it stays bounded when the reference is the path's end point nearer
    // than d0 (as PP's d0^2), instead of growing like 1/d.
    let l = arc_length(d0, alpha);
    let psi = wrap_angle(theta_e - 2.0 * alpha);
    let rot = if k.is_infinite() || l.is_infinite() {
        0.0
    } else {
        psi / (k * l)
    };
    (kappa_pp + rot).clamp(-KAPPA_MAX, KAPPA_MAX)
}

/// The Vector Pursuit tracker.
#[derive(Debug, Clone)]
pub struct VectorPursuit {
    pub params: VpParams,
    nav: Navigator,
}

impl VectorPursuit {
    pub fn new(params: VpParams) -> Self {
        Self {
            params,
            nav: Navigator::new(),
        }
    }
}

impl Tracker for VectorPursuit {
    fn box_clone(&self) -> Box<dyn Tracker> {
        Box::new(self.clone())
    }
    fn compute(&mut self, pose: Pose, path: &Path) -> TrackerOutput {
        let VpParams { d0, speed, k } = self.params;
        if !pose.is_finite() || !self.params.is_valid() {
            return TrackerOutput::stop_at(path, self.nav.reference_d());
        }
        let (reference_d, reference) = self.nav.update(pose, path, d0);
        let (e_x, e_y) = robot_frame_error(pose, reference);
        let theta_e = wrap_angle(path.heading(reference_d) - pose.phi);
        let curvature = vp_curvature(e_x, e_y, theta_e, d0, k);
        TrackerOutput::constant_speed(speed, curvature, reference, reference_d)
    }

    fn reset(&mut self) {
        self.nav.reset();
    }

    fn name(&self) -> &'static str {
        "vp"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::Segment;
    use crate::tracker::{PpParams, PurePursuit};
    use proto::geom::Command;
    use std::f64::consts::{FRAC_PI_2, PI};

    const DT: f64 = 0.01;

    fn vp(d0: f64, k: f64) -> VectorPursuit {
        VectorPursuit::new(VpParams { d0, speed: 0.2, k })
    }

    /// Unicycle (Euler, DT) under the tracker; returns the poses.
    fn drive(tr: &mut dyn Tracker, path: &Path, start: Pose, steps: usize) -> Vec<Pose> {
        let mut pose = start;
        let mut out = Vec::with_capacity(steps);
        for _ in 0..steps {
            if path.at_goal(pose.x, pose.y, 0.05) {
                break;
            }
            let c = tr.compute(pose, path).cmd;
            assert!(c.is_finite());
            pose.x += c.v * pose.phi.cos() * DT;
            pose.y += c.v * pose.phi.sin() * DT;
            pose.phi += c.omega * DT;
            out.push(pose);
        }
        out
    }

    #[test]
    fn straight_line_converges_from_offsets() {
        let path = Path::straight(5.0).unwrap();
        for &(y0, phi0) in &[(0.15, 0.0), (-0.2, 0.3), (0.1, -0.5)] {
            let mut tr = vp(0.2, VpParams::DEFAULT_K);
            let poses = drive(&mut tr, &path, Pose::new(0.0, y0, phi0), 4000);
            let last = poses.last().unwrap();
            assert!(path.at_goal(last.x, last.y, 0.05), "{y0}: {last:?}");
            let tail = poses
                .iter()
                .filter(|p| p.x > 2.5 && p.x < 4.5)
                .map(|p| p.y.abs())
                .fold(0.0, f64::max);
            assert!(tail < 2e-3, "offset {y0}: |y| {tail} late in the run");
        }
    }

    #[test]
    fn circle_steady_error_is_small() {
        // Three quarters of a left circle of radius 1 m, centre (0, 1), started on it.
        let path = Path::from_segments(
            "circle",
            Pose::new(0.0, 0.0, 0.0),
            vec![Segment::Arc {
                curvature: 1.0,
                length: 1.5 * PI,
            }],
        )
        .unwrap();
        for k in [2.0, VpParams::DEFAULT_K, 10.0] {
            let mut tr = vp(0.2, k);
            let poses = drive(&mut tr, &path, path.start_pose(), 3000);
            // Middle third (away from the start and the end-point approach): distance to
            // the circle centred at (0, 1).
            let n = poses.len();
            assert!(n > 2000, "{n} steps");
            let worst = poses[n / 3..2 * n / 3]
                .iter()
                .map(|p| (p.x.hypot(p.y - 1.0) - 1.0).abs())
                .fold(0.0, f64::max);
            println!("VP k {k} circle R 1: steady |error| <= {worst:.2e} m");
            assert!(worst < 1e-3, "k {k}: {worst}");
        }
    }

    #[test]
    fn orientation_term_off_is_pure_pursuit() {
        // k = +inf: the rotation screw has no weight, the curvature is PP's.
        let path = Path::builtin("ispace").unwrap();
        let p = PpParams {
            d0: 0.15,
            speed: 0.2,
        };
        let mut pp = PurePursuit::new(p);
        let mut v = VectorPursuit::new(VpParams {
            d0: p.d0,
            speed: p.speed,
            k: f64::INFINITY,
        });
        let mut pose = path.start_pose();
        pose.y += 0.05;
        for _ in 0..3000 {
            let a = pp.compute(pose, &path);
            let b = v.compute(pose, &path);
            assert_eq!(a, b, "at {pose:?}");
            pose.x += a.cmd.v * pose.phi.cos() * DT;
            pose.y += a.cmd.v * pose.phi.sin() * DT;
            pose.phi += a.cmd.omega * DT;
        }
        // And a large k tends to it.
        for &(ex, ey, th) in &[(0.19, 0.06, 0.3), (0.1, -0.17, -1.0)] {
            let pp_k = 2.0 * ey / 0.04;
            let big = vp_curvature(ex, ey, th, 0.2, 1e9);
            assert!((big - pp_k).abs() < 1e-7, "{big} {pp_k}");
        }
    }

    #[test]
    fn screw_sum_centre_matches_the_closed_form() {
        // Sum of the two rotation screws (rates w_t about PP's centre (0, R_pp), w_r about
        // the robot): centre y_c = w_t R_pp / (w_t + w_r), with w_t = phi / t, w_r = psi /
        // (k t). The closed form is k phi R_pp / ((k - 1) phi + theta_e).
        let (d0, k) = (0.25f64, 3.0);
        for &(alpha, th) in &[(0.3f64, 0.1f64), (-0.5, 0.2), (0.9, 1.5), (0.2, -0.4)] {
            let (ex, ey) = (d0 * alpha.cos(), d0 * alpha.sin());
            let r_pp = d0 * d0 / (2.0 * ey);
            let phi = 2.0 * alpha;
            let (wt, wr) = (phi, (th - phi) / k);
            let y_c = wt * r_pp / (wt + wr);
            let closed = k * phi * r_pp / ((k - 1.0) * phi + th);
            assert!((y_c - closed).abs() < 1e-12);
            let kappa = vp_curvature(ex, ey, th, d0, k);
            assert!((kappa - 1.0 / y_c).abs() < 1e-9, "{kappa} vs {}", 1.0 / y_c);
        }
    }

    #[test]
    fn degenerate_cases_stay_finite() {
        let (d0, k) = (0.2, 4.0);
        // Straight ahead and aligned: no turn; misaligned: the orientation term alone.
        assert_eq!(vp_curvature(0.2, 0.0, 0.0, d0, k), 0.0);
        assert!((vp_curvature(0.2, 0.0, 0.4, d0, k) - 0.4 / (k * 0.2)).abs() < 1e-12);
        // Reference on the robot: straight.
        assert_eq!(vp_curvature(0.0, 0.0, 1.0, d0, k), 0.0);
        // Straight behind: PP's curvature (0), no NaN.
        assert_eq!(vp_curvature(-0.2, 0.0, 0.5, d0, k), 0.0);
        // Heading errors of +-pi: finite, and the wrap makes +pi and -pi agree.
        let a = vp_curvature(0.15, 0.1, PI, d0, k);
        let b = vp_curvature(0.15, 0.1, -PI, d0, k);
        assert!(a.is_finite() && (a - b).abs() < 1e-9, "{a} {b}");
        // Beside the robot.
        assert!(vp_curvature(0.0, 0.2, FRAC_PI_2, d0, k).is_finite());
        // Huge values are clamped.
        assert!(vp_curvature(1e-8, 1e-8, 3.0, 1e-6, 1.0 + 1e-12).abs() <= KAPPA_MAX);
    }

    #[test]
    fn bad_input_gives_stop() {
        let path = Path::straight(2.0).unwrap();
        let mut tr = vp(0.2, 4.0);
        for pose in [
            Pose::new(f64::NAN, 0.0, 0.0),
            Pose::new(0.0, f64::INFINITY, 0.0),
            Pose::new(0.0, 0.0, f64::NEG_INFINITY),
        ] {
            assert_eq!(tr.compute(pose, &path).cmd, Command::STOP);
        }
        assert!(tr.compute(Pose::new(0.0, 0.0, 0.0), &path).cmd.v > 0.0);
        for (d0, k, speed) in [
            (0.0, 4.0, 0.2),
            (f64::NAN, 4.0, 0.2),
            (0.2, 1.0, 0.2),
            (0.2, f64::NAN, 0.2),
            (0.2, 4.0, f64::INFINITY),
        ] {
            let mut t = VectorPursuit::new(VpParams { d0, speed, k });
            assert_eq!(
                t.compute(Pose::new(0.0, 0.0, 0.0), &path).cmd,
                Command::STOP
            );
        }
        assert_eq!(tr.name(), "vp");
    }

    #[test]
    fn orientation_term_damps_the_approach() {
        // Aligned with the path but off it: VP turns less than PP (the rotation screw
        // keeps the heading); heading towards the path: VP counter-steers earlier.
        let (d0, k) = (0.2, 4.0);
        let (ex, ey) = ((d0 * d0 - 0.01f64).sqrt(), -0.1);
        let pp = 2.0 * ey / (d0 * d0);
        let aligned = vp_curvature(ex, ey, 0.0, d0, k);
        assert!(aligned < 0.0 && aligned > pp, "{aligned} {pp}");
        // Robot at y = 0.1 heading -0.5 rad towards the line: theta_e = +0.5.
        let (s, c) = (-0.5f64).sin_cos();
        let (dx, dy) = (0.15, -0.1);
        let (ex2, ey2) = (c * dx + s * dy, -s * dx + c * dy);
        let pp2 = 2.0 * ey2 / (d0 * d0);
        assert!(vp_curvature(ex2, ey2, 0.5, d0, k) > pp2);
    }
}
