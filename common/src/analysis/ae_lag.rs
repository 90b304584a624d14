//! The robot's speed lag in the Accumulated-Effect map: the true distance per period
//! includes the coast-down area (`docs/EXPERIMENTS.md`, "The speed lag").
//!
//! Both wheels follow their speed references with the same first-order lag of time
//! constant `tau` (Chapter II's 0.2756 s; the UGV model is calibrated to it), so the body
//! speeds `v` and `omega` do too. Over one sampling period `T` the reference `(v_i, w_i)`
//! is held and the actual speed starting from `u_i` is
//! `u(t) = v_i + (u_i - v_i) e^{-t/tau}`. Its integral is the distance per period
//!
//! `s_i = v_i T + (u_i - v_i) tau (1 - e^{-T/tau})`,
//!
//! the nominal `v_i T` plus the coast-down area `(u_i - v_i) tau (1 - e^{-T/tau})` left
//! over from the previous reference (negative while speeding up, positive while coasting
//! down after the reference dropped), and the next period starts from
//! `u_{i+1} = v_i + (u_i - v_i) e^{-T/tau}`. From rest (`u_0 = 0`) the first period gives
//! `s_0 = v T [1 - (tau/T)(1 - e^{-T/tau})] < v T`, which tends to `v T` as `T/tau` grows.
//! The same law holds for `omega` and the heading change.

use serde::Serialize;

/// The speed lag of the map: sampling period and first-order time constant (s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Lag {
    pub period: f64,
    pub tau: f64,
}

/// Substeps per period used to integrate the pose along the lagged speeds.
pub const SUBSTEPS: usize = 20;

/// Distance (or angle) covered in `dt` by a first-order response from `u0` towards `v`.
pub fn period_distance(u0: f64, v: f64, dt: f64, tau: f64) -> f64 {
    if tau <= 0.0 {
        return v * dt;
    }
    v * dt + (u0 - v) * tau * (1.0 - (-dt / tau).exp())
}

/// Speed after `dt` of a first-order response from `u0` towards `v`.
pub fn speed_after(u0: f64, v: f64, dt: f64, tau: f64) -> f64 {
    if tau <= 0.0 {
        return v;
    }
    v + (u0 - v) * (-dt / tau).exp()
}

/// Lagged body speeds carried between periods.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Speeds {
    pub v: f64,
    pub omega: f64,
}

/// Move the pose `(x, y, phi)` through one period of reference `(v, omega)` with the lag,
/// starting from `speeds`; returns the new speeds. Each substep moves along the arc of its
/// exact distance and heading change.
pub fn advance(lag: Lag, speeds: Speeds, v: f64, omega: f64, pose: &mut (f64, f64, f64)) -> Speeds {
    let h = lag.period / SUBSTEPS as f64;
    // e^{-h/tau} once per period: the same closed forms as [`period_distance`] and
    // [`speed_after`].
    let (decay, area) = if lag.tau > 0.0 {
        let e = (-h / lag.tau).exp();
        (e, lag.tau * (1.0 - e))
    } else {
        (0.0, 0.0)
    };
    let mut s = speeds;
    for _ in 0..SUBSTEPS {
        let ds = v * h + (s.v - v) * area;
        let dphi = omega * h + (s.omega - omega) * area;
        let chord = if dphi.abs() < 1e-12 {
            ds
        } else {
            2.0 * (dphi / 2.0).sin() * ds / dphi
        };
        pose.0 += chord * (pose.2 + dphi / 2.0).cos();
        pose.1 += chord * (pose.2 + dphi / 2.0).sin();
        pose.2 += dphi;
        s = Speeds {
            v: v + (s.v - v) * decay,
            omega: omega + (s.omega - omega) * decay,
        };
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_rest_the_distance_is_below_nominal_and_converges_as_t_grows() {
        let (v, tau) = (0.1, 0.2756);
        let mut prev_ratio = 0.0;
        for t in [0.05, 0.1, 0.3, 1.0, 3.0, 10.0] {
            let s = period_distance(0.0, v, t, tau);
            let ratio = s / (v * t);
            assert!(s < v * t && ratio > prev_ratio, "T {t}: {s} vs {}", v * t);
            prev_ratio = ratio;
        }
        // 1 - (tau/T)(1 - e^{-T/tau}) at T = 10 tau: 0.9000454
        let r = period_distance(0.0, 1.0, 10.0 * tau, tau) / (10.0 * tau);
        assert!((r - (1.0 - 0.1 * (1.0 - (-10.0f64).exp()))).abs() < 1e-12);
        assert!(prev_ratio > 0.97);
    }

    #[test]
    fn coasting_down_adds_distance_and_the_total_area_is_conserved() {
        let (tau, t) = (0.2756, 0.1);
        // Reference dropped from 0.1 to 0.05: farther than 0.05 T.
        assert!(period_distance(0.1, 0.05, t, tau) > 0.05 * t);
        // A pulse of v for one period then 0 forever: spin-up + coast-down = v T.
        let u1 = speed_after(0.0, 0.1, t, tau);
        let total = period_distance(0.0, 0.1, t, tau) + period_distance(u1, 0.0, 1e3, tau);
        assert!((total - 0.1 * t).abs() < 1e-12, "{total}");
    }

    #[test]
    fn advance_matches_the_closed_form_distance_on_a_straight_line() {
        let lag = Lag {
            period: 0.1,
            tau: 0.2756,
        };
        let mut pose = (0.0, 0.0, 0.0);
        let s = advance(lag, Speeds::default(), 0.09, 0.0, &mut pose);
        assert!((pose.0 - period_distance(0.0, 0.09, 0.1, 0.2756)).abs() < 1e-12);
        assert!((s.v - speed_after(0.0, 0.09, 0.1, 0.2756)).abs() < 1e-15);
        // Zero time constant: the ideal step.
        let mut p2 = (0.0, 0.0, 0.0);
        advance(
            Lag {
                period: 0.1,
                tau: 0.0,
            },
            Speeds::default(),
            0.09,
            0.0,
            &mut p2,
        );
        assert!((p2.0 - 0.009).abs() < 1e-15);
    }
}
