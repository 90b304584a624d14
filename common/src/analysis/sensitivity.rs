//! Chapter III (`docs/EXPERIMENTS.md`): one RTT period while the robot, going straight,
//! meets an arc of curvature `kappa` at speed `v` with delay `tau`. The swept error area is
//! `J = (1/2) v tau / kappa - (1/2) arctan(v tau kappa) / kappa^2` (m^2), with analytic
//! sensitivities `S_gamma = dJ/dgamma` and tolerable changes `d_gamma = dJ / S_gamma`.
//! All functions need `v, tau, kappa > 0` (they return NaN otherwise).

use serde::Serialize;

/// J and its sensitivities at one point, and the tolerable changes for `dj`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sensitivity {
    pub j: f64,
    pub s_tau: f64,
    pub s_kappa: f64,
    pub s_v: f64,
    pub d_tau: f64,
    pub d_kappa: f64,
    pub d_v: f64,
}

fn valid(v: f64, tau: f64, kappa: f64) -> bool {
    [v, tau, kappa].iter().all(|x| x.is_finite() && *x > 0.0)
}

/// The swept-area cost `J(v, tau, kappa)` (m^2).
pub fn cost(v: f64, tau: f64, kappa: f64) -> f64 {
    if !valid(v, tau, kappa) {
        return f64::NAN;
    }
    let u = v * tau * kappa;
    0.5 * v * tau / kappa - 0.5 * u.atan() / (kappa * kappa)
}

/// Analytic J, S_tau, S_kappa, S_v and `d_gamma = dj / S_gamma`.
pub fn sensitivity(v: f64, tau: f64, kappa: f64, dj: f64) -> Sensitivity {
    if !valid(v, tau, kappa) {
        let n = f64::NAN;
        return Sensitivity {
            j: n,
            s_tau: n,
            s_kappa: n,
            s_v: n,
            d_tau: n,
            d_kappa: n,
            d_v: n,
        };
    }
    let u = v * tau * kappa;
    let q = 1.0 / (1.0 + u * u);
    let s_tau = 0.5 * (v / kappa) * (1.0 - q);
    let s_kappa = -0.5 * (v * tau / (kappa * kappa)) * (1.0 + q) + u.atan() / kappa.powi(3);
    let s_v = 0.5 * (tau / kappa) * (1.0 - q);
    Sensitivity {
        j: cost(v, tau, kappa),
        s_tau,
        s_kappa,
        s_v,
        d_tau: dj / s_tau,
        d_kappa: dj / s_kappa,
        d_v: dj / s_v,
    }
}

/// The same one-period scenario measured in simulation instead of the closed form: the
/// full UGV model (`crate::ugv`, settled at speed `v` going straight), reaching the start
/// of a left arc of curvature `kappa` tangentially, holds its straight command for `tau`
/// (the command to turn is one RTT late); the swept error area is `sum D ds` with `D` the
/// exact distance to the path (`Path::nearest`) and `ds` the distance the robot moved,
/// integrated every 1 ms. To leading order in `u = v tau kappa` both are `u^3 / (6 kappa^2)`;
/// they part at larger `u`, where the closed form's geometry is an approximation.
pub fn simulated_cost(params: &crate::ugv::UgvParams, v: f64, tau: f64, kappa: f64) -> f64 {
    use crate::path::{Path, Segment};
    use proto::geom::{Command, Pose};
    if !valid(v, tau, kappa) {
        return f64::NAN;
    }
    let turn = std::f64::consts::FRAC_PI_2.min(10.0 * v * tau * kappa);
    let Ok(path) = Path::from_segments(
        "sensitivity",
        Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        vec![
            Segment::Line { length: 1.0 },
            Segment::Arc {
                curvature: kappa,
                length: turn / kappa,
            },
        ],
    ) else {
        return f64::NAN;
    };
    let straight = Command::new(v, 0.0);
    let mut ugv = crate::gsm::predict::reconstruct(
        params,
        Pose::new(0.0, 1.0, std::f64::consts::FRAC_PI_2),
        straight,
    );
    ugv.set_command(straight);
    let dt = 1e-3;
    let n = (tau / dt).round().max(1.0) as usize;
    let h = tau / n as f64;
    let (mut area, mut prev_d) = (0.0, 0.0);
    let mut prev = ugv.pose();
    for _ in 0..n {
        ugv.step(h);
        let p = ugv.pose();
        let d = path.nearest(p.x, p.y).distance;
        let ds = ((p.x - prev.x).powi(2) + (p.y - prev.y).powi(2)).sqrt();
        area += 0.5 * (d + prev_d) * ds;
        (prev, prev_d) = (p, d);
    }
    area
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central difference of J in one coordinate, step scaled to the value.
    fn fd(f: impl Fn(f64) -> f64, x: f64) -> f64 {
        let h = 1e-5 * x;
        (f(x + h) - f(x - h)) / (2.0 * h)
    }

    #[test]
    fn analytic_derivatives_match_finite_differences_over_the_published_grid() {
        for v in [0.1, 0.2, 0.3] {
            for tau in [0.1, 0.2, 0.3, 0.4, 0.5] {
                for kappa in [1.0, 2.0, 3.0, 4.0, 5.0] {
                    let s = sensitivity(v, tau, kappa, 1e-4);
                    let checks = [
                        (s.s_tau, fd(|t| cost(v, t, kappa), tau)),
                        (s.s_kappa, fd(|k| cost(v, tau, k), kappa)),
                        (s.s_v, fd(|x| cost(x, tau, kappa), v)),
                    ];
                    for (a, n) in checks {
                        assert!(
                            (a - n).abs() <= 1e-6 * n.abs().max(1e-9),
                            "v {v} tau {tau} kappa {kappa}: analytic {a} fd {n}"
                        );
                    }
                    assert!((s.d_tau * s.s_tau - 1e-4).abs() < 1e-15);
                }
            }
        }
    }

    #[test]
    fn simulated_one_period_area_matches_the_closed_form_for_small_u() {
        let p = crate::ugv::UgvParams::ana2();
        // u = v tau kappa = 0.18: the two agree to a few per cent.
        let (a, s) = (cost(0.2, 0.3, 3.0), simulated_cost(&p, 0.2, 0.3, 3.0));
        assert!((s / a - 1.0).abs() < 0.05, "analytic {a} simulated {s}");
        // Both grow with tau.
        assert!(simulated_cost(&p, 0.2, 0.4, 3.0) > s);
    }

    #[test]
    fn cost_is_positive_and_grows_with_speed_and_delay() {
        let s = sensitivity(0.2, 0.3, 3.0, 1e-4);
        assert!(s.j > 0.0 && s.s_tau > 0.0 && s.s_v > 0.0);
        // Small u: J ~ v^3 tau^3 kappa / 6 (Taylor), so J grows with kappa there too.
        let j = cost(0.01, 0.01, 1.0);
        assert!((j / (1e-12 / 6.0) - 1.0).abs() < 1e-3, "{j}");
        assert!(cost(0.0, 0.3, 3.0).is_nan() && sensitivity(0.2, -1.0, 3.0, 1e-4).j.is_nan());
    }
}
