//! Chapter II's Accumulated-Effect (AE) method (`docs/EXPERIMENTS.md`): tune a
//! geometric tracker's look-ahead `d0` on a circle of radius `R_path` with a discrete
//! state transition, before the tracker goes on a network.
//!
//! Geometry (an exact world-frame version of Chapter II's relative-coordinate map): the
//! circle is centred at the origin, the robot runs counter-clockwise. One step: the
//! reference point is the intersection of the path circle with the circle of radius `d0`
//! about the robot that lies ahead (counter-clockwise); no intersection (the robot is
//! farther than `d0` from the path) rejects this `d0`. The algorithm picks the curvature
//! (PP: `2 e_y / d0^2`; QC: `2 A` with `A = sgn(e_x) e_y / e_x^2`; VP:
//! [`crate::tracker::vp_curvature`] with the circle's tangent heading at the reference,
//! `theta_ref + pi/2` for the counter-clockwise run), the robot moves `s`
//! along that arc (QC: `s / (1 + |A|)`, its speed law `K = alpha / (1 + |A|)`), and the
//! state `x_b = [signed distance to the circle (outside > 0), heading error]` is read off.
//!
//! `d0*` for `(R_path, s)`: among candidate `d0` longer than the step `s` (a shorter
//! look-ahead puts the reference behind the robot's next position), those whose steady state `x_b*` has
//! `|x_b*| <= epsilon_e` and which never get rejected; the one that converges (to within
//! [`SETTLE_TOL`] of `x_b*`, for good) in the fewest steps from the start state
//! ([`START_OFFSET`] outside the circle, tangent heading); ties go to the smaller `|x_b*|`.
//! With a [`Lag`] the step is not the nominal `s`: see [`trial_lag`].
//! VP's `d0*` is for a fixed gain `k` (the caller's).

use crate::analysis::ae_lag::{advance, Lag, Speeds};
use serde::Serialize;

/// Start state: this far outside the circle (m), heading along the tangent.
pub const START_OFFSET: f64 = 0.05;
/// Converged when within this of the steady state (m).
pub const SETTLE_TOL: f64 = 1e-3;
/// Steps simulated per candidate.
pub const MAX_STEPS: usize = 2000;

/// The tracker whose look-ahead is tuned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Algorithm {
    Pp,
    Qc,
    /// Vector Pursuit with gain `k`.
    Vp {
        k: f64,
    },
}

/// What one `d0` does on one circle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trial {
    pub d0: f64,
    /// Steady-state signed distance (m), NaN if rejected or not settled.
    pub steady: f64,
    /// Steps to settle, `None` if it never did.
    pub steps: Option<usize>,
    pub rejected: bool,
}

/// Curvature the algorithm commands for the reference `(e_x, e_y)` in the robot frame
/// (`theta_e`: the path's heading there minus the robot's), and the fraction of `s` it
/// moves.
fn decide(alg: Algorithm, d0: f64, e_x: f64, e_y: f64, theta_e: f64) -> (f64, f64) {
    match alg {
        Algorithm::Pp => (2.0 * e_y / (d0 * d0), 1.0),
        Algorithm::Vp { k } => (crate::tracker::vp_curvature(e_x, e_y, theta_e, d0, k), 1.0),
        Algorithm::Qc => {
            let a = crate::tracker::parabola_a(e_x, e_y);
            (2.0 * a, 1.0 / (1.0 + a.abs()))
        }
    }
}

/// Reference point ahead on the circle `|p| = r` at distance `d0` from `(x, y)`.
fn reference(r: f64, x: f64, y: f64, d0: f64) -> Option<[f64; 2]> {
    let dist = (x * x + y * y).sqrt();
    if dist < 1e-12 || d0 < (dist - r).abs() || d0 > dist + r {
        return None;
    }
    // Angle at the origin between the robot and the reference (law of cosines).
    let c = ((dist * dist + r * r - d0 * d0) / (2.0 * dist * r)).clamp(-1.0, 1.0);
    let th = y.atan2(x) + c.acos();
    Some([r * th.cos(), r * th.sin()])
}

/// Iterate the ideal AE map for one `d0` (the robot moves exactly `s` per period).
pub fn trial(alg: Algorithm, r_path: f64, s: f64, d0: f64) -> Trial {
    trial_lag(alg, r_path, s, d0, None)
}

/// Iterate the AE map for one `d0`; with `lag`, the robot starts at rest and its speeds
/// follow the references `(s/T, s kappa/T)` (QC: times `1/(1+|A|)`) with the first-order
/// lag of [`crate::analysis::ae_lag`], so the distance per period includes the spin-up and
/// coast-down areas.
pub fn trial_lag(alg: Algorithm, r_path: f64, s: f64, d0: f64, lag: Option<Lag>) -> Trial {
    let (mut x, mut y, mut phi) = (r_path + START_OFFSET, 0.0, std::f64::consts::FRAC_PI_2);
    let mut speeds = Speeds::default();
    let mut hist = Vec::with_capacity(MAX_STEPS);
    for _ in 0..MAX_STEPS {
        let Some(p) = reference(r_path, x, y, d0) else {
            return Trial {
                d0,
                steady: f64::NAN,
                steps: None,
                rejected: true,
            };
        };
        let (dx, dy) = (p[0] - x, p[1] - y);
        let (sn, cs) = phi.sin_cos();
        let (e_x, e_y) = (cs * dx + sn * dy, -sn * dx + cs * dy);
        // Tangent heading of the counter-clockwise circle at the reference.
        let theta_e = crate::geom::wrap_angle(p[1].atan2(p[0]) + std::f64::consts::FRAC_PI_2 - phi);
        let (kappa, frac) = decide(alg, d0, e_x, e_y, theta_e);
        let step = s * frac;
        if let Some(lag) = lag {
            let v = step / lag.period;
            let mut pose = (x, y, phi);
            speeds = advance(lag, speeds, v, v * kappa, &mut pose);
            (x, y, phi) = pose;
        } else {
            let dphi = step * kappa;
            let chord = if dphi.abs() < 1e-12 {
                step
            } else {
                2.0 * (dphi / 2.0).sin() / kappa
            };
            x += chord * (phi + dphi / 2.0).cos();
            y += chord * (phi + dphi / 2.0).sin();
            phi += dphi;
        }
        let xb = (x * x + y * y).sqrt() - r_path;
        if !xb.is_finite() || xb.abs() > 10.0 * r_path {
            return Trial {
                d0,
                steady: f64::NAN,
                steps: None,
                rejected: false,
            };
        }
        hist.push(xb);
    }
    // Steady state: mean of the last 10 % (a small limit cycle averages out).
    let tail = &hist[hist.len() * 9 / 10..];
    let steady = tail.iter().sum::<f64>() / tail.len() as f64;
    let spread = tail.iter().map(|v| (v - steady).abs()).fold(0.0, f64::max);
    if spread > SETTLE_TOL {
        return Trial {
            d0,
            steady: f64::NAN,
            steps: None,
            rejected: false,
        };
    }
    let last_out = hist.iter().rposition(|v| (v - steady).abs() > SETTLE_TOL);
    Trial {
        d0,
        steady,
        steps: Some(last_out.map_or(0, |i| i + 1)),
        rejected: false,
    }
}

/// The candidate look-aheads: 0.01 to 1.00 m in 5 mm steps.
pub fn candidates() -> Vec<f64> {
    (2..=200).map(|k| k as f64 * 0.005).collect()
}

/// `d0*` for one circle and step (see the module doc), `None` if no candidate qualifies.
pub fn best_d0(alg: Algorithm, r_path: f64, s: f64, eps_e: f64) -> Option<Trial> {
    best_d0_lag(alg, r_path, s, eps_e, None)
}

/// As [`best_d0`], on the map with the speed lag `lag` (`None`: the ideal map).
pub fn best_d0_lag(
    alg: Algorithm,
    r_path: f64,
    s: f64,
    eps_e: f64,
    lag: Option<Lag>,
) -> Option<Trial> {
    candidates()
        .into_iter()
        .filter(|d0| *d0 > s)
        .map(|d0| trial_lag(alg, r_path, s, d0, lag))
        .filter(|t| !t.rejected && t.steps.is_some() && t.steady.abs() <= eps_e)
        .min_by(|a, b| {
            a.steps
                .cmp(&b.steps)
                .then(a.steady.abs().total_cmp(&b.steady.abs()))
        })
}

/// QC's `d0 = d_max / (1 + beta |A|)` fitted, per step `s`, over the circles, with
/// `A = 1 / (2 R_path)`: least squares of `1/d0 = 1/d_max + (beta/d_max) A`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DmaxBeta {
    pub s_ugv: f64,
    pub d_max: f64,
    pub beta: f64,
    /// `d0*` of the smallest circle.
    pub d_min: f64,
}

pub fn fit_dmax_beta(s_ugv: f64, r_path: &[f64], d0: &[Option<f64>]) -> Option<DmaxBeta> {
    let pts: Vec<(f64, f64, f64)> = r_path
        .iter()
        .zip(d0)
        .filter_map(|(r, d)| d.map(|d| (1.0 / (2.0 * r), 1.0 / d, *r)))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let icpt = my - slope * mx;
    let d_max = 1.0 / icpt;
    let smallest = pts.iter().min_by(|a, b| a.2.total_cmp(&b.2))?;
    Some(DmaxBeta {
        s_ugv,
        d_max,
        beta: slope * d_max,
        d_min: 1.0 / smallest.1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pp_on_a_large_circle_settles_close_to_it() {
        let t = trial(Algorithm::Pp, 1.2, 0.01, 0.2);
        assert!(!t.rejected && t.steps.is_some(), "{t:?}");
        // On the circle with tangent heading, PP's arc through the reference point is the
        // circle itself: the map's fixed point is exactly on the path.
        assert!(t.steady.abs() < 1e-9, "{t:?}");
        // QC's parabola is not an arc of the circle: it settles off it, but close.
        let q = trial(Algorithm::Qc, 1.2, 0.01, 0.2);
        assert!(q.steps.is_some() && q.steady.abs() < 0.05, "{q:?}");
    }

    #[test]
    fn a_look_ahead_shorter_than_the_offset_is_rejected() {
        assert!(trial(Algorithm::Pp, 0.6, 0.05, 0.02).rejected);
    }

    #[test]
    fn best_d0_qualifies_and_grows_with_the_step() {
        let a = best_d0(Algorithm::Pp, 0.6, 0.01, 0.05).unwrap();
        let b = best_d0(Algorithm::Pp, 0.6, 0.15, 0.05).unwrap();
        assert!(a.steady.abs() <= 0.05 && b.steady.abs() <= 0.05);
        assert!(b.d0 >= a.d0, "{a:?} {b:?}");
        assert!(best_d0(Algorithm::Qc, 1.2, 0.05, 0.05).is_some());
    }

    #[test]
    fn a_vanishing_lag_reproduces_the_ideal_map() {
        let tiny = Some(Lag {
            period: 0.1,
            tau: 1e-6,
        });
        for alg in [Algorithm::Pp, Algorithm::Qc] {
            let a = trial(alg, 0.6, 0.05, 0.2);
            let b = trial_lag(alg, 0.6, 0.05, 0.2, tiny);
            assert!((a.steady - b.steady).abs() < 1e-4, "{a:?} {b:?}");
        }
        // The calibrated lag changes the transient the criterion ranks by.
        let lag = Some(Lag {
            period: 0.1,
            tau: 0.2756,
        });
        let a = trial(Algorithm::Pp, 0.6, 0.01, 0.2);
        let b = trial_lag(Algorithm::Pp, 0.6, 0.01, 0.2, lag);
        assert!(
            a.steps.is_some() && b.steps.is_some() && a.steps != b.steps,
            "{a:?} {b:?}"
        );
    }

    #[test]
    fn vp_settles_on_the_circle_and_tends_to_pp_for_large_k() {
        // On the circle with tangent heading PP's arc is the circle and the residual
        // heading error is 0: VP's fixed point is on the path as well.
        let v = trial(Algorithm::Vp { k: 4.0 }, 1.2, 0.01, 0.2);
        assert!(v.steps.is_some() && v.steady.abs() < 1e-9, "{v:?}");
        let p = trial(Algorithm::Pp, 0.6, 0.05, 0.2);
        let inf = trial(Algorithm::Vp { k: f64::INFINITY }, 0.6, 0.05, 0.2);
        assert_eq!(p.steps, inf.steps);
        assert!((p.steady - inf.steady).abs() < 1e-12);
        // With the speed lag VP settles on the circle too, and a d0* exists.
        let lag = Some(Lag {
            period: 0.1,
            tau: 0.2756,
        });
        let v = trial_lag(Algorithm::Vp { k: 4.0 }, 0.6, 0.01, 0.12, lag);
        assert!(v.steps.is_some() && v.steady.abs() < 1e-6, "{v:?}");
        assert!(best_d0_lag(Algorithm::Vp { k: 4.0 }, 1.2, 0.01, 0.05, lag).is_some());
    }

    #[test]
    fn dmax_beta_fit_recovers_the_law() {
        let (dmax, beta) = (0.25, 0.75);
        let r = [0.15, 0.6, 1.2, 1.8];
        let d: Vec<Option<f64>> = r
            .iter()
            .map(|r| Some(dmax / (1.0 + beta / (2.0 * r))))
            .collect();
        let f = fit_dmax_beta(0.05, &r, &d).unwrap();
        assert!(
            (f.d_max - dmax).abs() < 1e-12 && (f.beta - beta).abs() < 1e-12,
            "{f:?}"
        );
        assert!((f.d_min - d[0].unwrap()).abs() < 1e-15);
    }
}
