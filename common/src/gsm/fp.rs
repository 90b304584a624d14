//! Feedback Preprocessor (FP, dissertation Chapter IV; `docs/GSM.md`): unicycle
//! prediction of the robot's pose `tau` seconds ahead at constant `(v, omega)`.
//!
//! The dissertation's closed form
//! `x_hat = x + (v/omega)(sin(phi + omega tau) - sin(phi))`,
//! `y_hat = y + (v/omega)(cos(phi) - cos(phi + omega tau))`
//! cancels catastrophically as `omega -> 0`. With the sum-to-product identities
//! `sin(a + t) - sin(a) = 2 cos(a + t/2) sin(t/2)` and
//! `cos(a) - cos(a + t) = 2 sin(a + t/2) sin(t/2)` it is rewritten exactly as
//! `x_hat = x + v tau sinc(omega tau / 2) cos(phi + omega tau / 2)` (same for `y` with sin),
//! where `sinc(u) = sin(u)/u` switches to its Taylor series below [`SINC_SERIES_BELOW`].
//! At `omega = 0` this is the straight line `x + v tau cos(phi)`; no division by
//! `omega` remains. Units: metres, radians, seconds; heading counter-clockwise from +x.

use proto::geom::{Command, Pose};

/// `|u|` below which [`sinc`] uses its Taylor series instead of `sin(u)/u`.
/// At `u = 1e-3` the first omitted term `u^8/362880` is ~3e-30 (far below `f64` epsilon)
/// and `sin(u)/u` itself is accurate to a few ulp, so the switch is seamless.
pub const SINC_SERIES_BELOW: f64 = 1e-3;

/// `sin(u)/u`, with `sinc(0) = 1`, accurate across `u = 0`.
pub fn sinc(u: f64) -> f64 {
    if u.abs() < SINC_SERIES_BELOW {
        let u2 = u * u;
        1.0 - u2 / 6.0 * (1.0 - u2 / 20.0 * (1.0 - u2 / 42.0))
    } else {
        u.sin() / u
    }
}

/// FP: unicycle prediction of the pose after `tau` seconds at `(v, omega)`.
///
/// `phi_hat = phi + omega tau` is not wrapped (the FP adds the increment to whatever
/// heading convention the pose uses). A non-finite input, or `tau <= 0`, returns `pose`
/// unchanged (nothing to predict, and no NaN is ever produced from finite input).
pub fn fp_predict(pose: Pose, vel: Command, tau: f64) -> Pose {
    if !pose.is_finite() || !vel.is_finite() || !tau.is_finite() || tau <= 0.0 {
        return pose;
    }
    let half = 0.5 * vel.omega * tau;
    let chord = vel.v * tau * sinc(half);
    let mid = pose.phi + half;
    let out = Pose::new(
        pose.x + chord * mid.cos(),
        pose.y + chord * mid.sin(),
        pose.phi + vel.omega * tau,
    );
    if out.is_finite() {
        out
    } else {
        pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn near(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn straight_line() {
        let p = fp_predict(Pose::new(1.0, 2.0, PI / 6.0), Command::new(0.5, 0.0), 0.4);
        assert!(near(p.x, 1.0 + 0.2 * (PI / 6.0).cos(), 1e-15));
        assert!(near(p.y, 2.0 + 0.2 * (PI / 6.0).sin(), 1e-15));
        assert_eq!(p.phi, PI / 6.0);
    }

    #[test]
    fn quarter_circle() {
        // Radius 0.5 m, counter-clockwise, starting at the origin heading +x:
        // a quarter turn ends at (0.5, 0.5) heading +y.
        let (r, v) = (0.5, 0.25);
        let omega = v / r;
        let tau = FRAC_PI_2 / omega;
        let p = fp_predict(Pose::new(0.0, 0.0, 0.0), Command::new(v, omega), tau);
        assert!(near(p.x, 0.5, 1e-12), "{p:?}");
        assert!(near(p.y, 0.5, 1e-12), "{p:?}");
        assert!(near(p.phi, FRAC_PI_2, 1e-12));
        // Clockwise from heading +y at (1, 0): ends at (1.5, 0.5) heading +x.
        let p = fp_predict(Pose::new(1.0, 0.0, FRAC_PI_2), Command::new(v, -omega), tau);
        assert!(near(p.x, 1.5, 1e-12) && near(p.y, 0.5, 1e-12), "{p:?}");
        assert!(near(p.phi, 0.0, 1e-12));
    }

    #[test]
    fn matches_spec_closed_form_away_from_zero() {
        let pose = Pose::new(-0.3, 0.7, 2.0);
        for &(v, w, tau) in &[(0.4, 1.3, 0.25), (-0.2, 3.0, 0.8), (1.0, -11.56, 0.2369)] {
            let p = fp_predict(pose, Command::new(v, w), tau);
            let xs = pose.x + v / w * ((pose.phi + w * tau).sin() - pose.phi.sin());
            let ys = pose.y + v / w * (pose.phi.cos() - (pose.phi + w * tau).cos());
            assert!(near(p.x, xs, 1e-13) && near(p.y, ys, 1e-13));
            assert!(near(p.phi, pose.phi + w * tau, 1e-15));
        }
    }

    #[test]
    fn continuous_across_series_threshold() {
        // Just below and just above the switch the two branches agree to rounding.
        let below = SINC_SERIES_BELOW * (1.0 - 1e-12);
        let above = SINC_SERIES_BELOW * (1.0 + 1e-12);
        assert!(near(sinc(below), sinc(above), 1e-15));
        assert!(near(sinc(-below), sinc(above), 1e-15));
        // And the predicted pose is continuous in omega across the switch.
        let pose = Pose::new(0.0, 0.0, 0.3);
        let tau = 0.25;
        let w_switch = 2.0 * SINC_SERIES_BELOW / tau;
        let a = fp_predict(pose, Command::new(0.45, w_switch * (1.0 - 1e-12)), tau);
        let b = fp_predict(pose, Command::new(0.45, w_switch * (1.0 + 1e-12)), tau);
        assert!(
            near(a.x, b.x, 1e-15) && near(a.y, b.y, 1e-15),
            "{a:?} {b:?}"
        );
        // Both sides also agree with the exact arc (radius v/omega) evaluated in a way
        // that does not cancel: chord 2 (v/omega) sin(omega tau / 2).
        for p in [a, b] {
            let w = w_switch;
            let chord = 2.0 * 0.45 / w * (0.5 * w * tau).sin();
            let mid = pose.phi + 0.5 * w * tau;
            assert!(near(p.x, chord * mid.cos(), 1e-14) && near(p.y, chord * mid.sin(), 1e-14));
        }
        // Series vs direct at a value inside the series region.
        let u: f64 = 5e-4;
        assert!(near(sinc(u), u.sin() / u, 4.5e-16));
        assert_eq!(sinc(0.0), 1.0);
    }

    #[test]
    fn tiny_omega_tends_to_straight_line() {
        let pose = Pose::new(0.0, 0.0, 1.0);
        let s = fp_predict(pose, Command::new(0.5, 0.0), 0.3);
        for w in [1e-300, 1e-12, 1e-8, -1e-8] {
            let p = fp_predict(pose, Command::new(0.5, w), 0.3);
            assert!(near(p.x, s.x, 1e-9) && near(p.y, s.y, 1e-9), "{w}: {p:?}");
        }
    }

    #[test]
    fn degenerate_inputs_return_pose() {
        let pose = Pose::new(1.0, 1.0, 0.0);
        let v = Command::new(0.3, 0.2);
        assert_eq!(fp_predict(pose, v, 0.0), pose);
        assert_eq!(fp_predict(pose, v, -1.0), pose);
        assert_eq!(fp_predict(pose, v, f64::NAN), pose);
        assert_eq!(fp_predict(pose, Command::new(f64::NAN, 0.0), 0.2), pose);
        assert_eq!(
            fp_predict(pose, Command::new(0.1, f64::INFINITY), 0.2),
            pose
        );
        // Huge but finite: overflow to inf is caught.
        assert_eq!(fp_predict(pose, Command::new(1e300, 0.0), 1e10), pose);
    }
}
