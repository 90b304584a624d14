//! Gain Scheduler law (dissertation Chapter V, Appendix C; `docs/GSM.md`): the predicted
//! one-period motion `J_A_hat(K; kappa, tau)` and `K_new`, the largest speed in
//! `[0, k_max]` whose `J_A_hat` stays within the tolerance `epsilon`, found by bisection.
//!
//! `J_A_hat = sqrt((2 - 2 cos(K kappa tau)) / kappa^2 + (K kappa tau)^2)`: the chord of the
//! arc the robot drives in one delay (metres) combined with its heading change (radians),
//! exactly as the dissertation writes it. With `s = K tau` (arc length) and
//! `2 - 2 cos(t) = 4 sin^2(t/2)` the first term is `(s sinc(kappa s / 2))^2`, which is how
//! it is evaluated here: no cancellation as `kappa -> 0`, and `kappa = 0` gives `|K tau|`.
//!
//! Monotonicity: `d(J^2)/ds = 2 sin(kappa s)/kappa + 2 kappa^2 s`, which is positive while
//! `kappa s <= pi`; and `J >= kappa s`, so for `epsilon < pi` every feasible `K` has
//! `kappa s <= epsilon < pi`. The feasible set is therefore the interval `[0, K_new]` and
//! bisection is exact (tested numerically in `tests::j_nondecreasing_on_grid`).
//!
//! Sign conventions: only `|kappa|` and `|tau|` matter (`J` is even in both).

use super::fp::sinc;

/// Relative tolerance of [`k_new_bisection`] on the bracket width.
pub const BISECTION_REL_TOL: f64 = 1e-9;

/// Safety cap on bisection steps (the tolerance needs about 30 from `k_max = 1`).
const MAX_BISECTION_STEPS: usize = 200;

/// `J_A_hat(K)` for speed `k` (m/s), curvature `kappa` (1/m) and delay `tau` (s).
pub fn j_a_hat(k: f64, kappa: f64, tau: f64) -> f64 {
    let s = k * tau;
    let theta = kappa * s;
    let chord = s * sinc(0.5 * theta);
    chord.hypot(theta)
}

/// `K_new(kappa, tau)` by bisection: the largest `K` in `[0, k_max]` with
/// `J_A_hat(K) <= epsilon`.
///
/// Negative `kappa` or `tau` use their magnitudes; `tau = 0` gives `k_max`. Guards (never
/// NaN): a non-finite `kappa`/`tau` (infinite curvature or delay), a NaN or non-positive
/// `epsilon`, or a non-finite or non-positive `k_max` give 0; `epsilon = inf` gives `k_max`.
/// The result always satisfies `J_A_hat(result) <= epsilon` and lies within
/// `BISECTION_REL_TOL` (relative) of the true boundary.
pub fn k_new_bisection(kappa: f64, tau: f64, epsilon: f64, k_max: f64) -> f64 {
    if !kappa.is_finite() || !tau.is_finite() || !k_max.is_finite() || k_max <= 0.0 {
        return 0.0;
    }
    if epsilon.is_nan() || epsilon <= 0.0 {
        return 0.0;
    }
    let (kappa, tau) = (kappa.abs(), tau.abs());
    let feasible = |k: f64| j_a_hat(k, kappa, tau) <= epsilon;
    if tau == 0.0 || feasible(k_max) {
        return k_max;
    }
    // Invariant: feasible(lo), !feasible(hi).
    let (mut lo, mut hi) = (0.0_f64, k_max);
    for _ in 0..MAX_BISECTION_STEPS {
        if hi - lo <= BISECTION_REL_TOL * hi {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if feasible(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// `K_new` without the top-speed cap: the largest `K >= 0` with `J_A_hat(K) <= epsilon`
/// (m/s). Because `J_A_hat` depends on `K` and `tau` only through `s = K tau`, this is
/// `S(kappa) / tau` (smooth in both arguments, unlike the capped `K_new`, which has a kink
/// where it meets `k_max`), and `K_new = min(k_max, k_free)`. `tau = 0` gives infinity;
/// the other guards are those of [`k_new_bisection`].
pub fn k_free(kappa: f64, tau: f64, epsilon: f64) -> f64 {
    if !kappa.is_finite() || !tau.is_finite() || epsilon.is_nan() || epsilon <= 0.0 {
        return 0.0;
    }
    let (kappa, tau) = (kappa.abs(), tau.abs());
    if tau == 0.0 || epsilon == f64::INFINITY {
        return f64::INFINITY;
    }
    // J(K) >= K tau sinc(pi/2) while the heading term is below pi, so 2 epsilon / tau is
    // infeasible for epsilon < pi; grow the bracket anyway for any other epsilon.
    let mut hi = 2.0 * epsilon / tau;
    for _ in 0..64 {
        if !hi.is_finite() || j_a_hat(hi, kappa, tau) > epsilon {
            break;
        }
        hi *= 2.0;
    }
    if !hi.is_finite() {
        return f64::INFINITY;
    }
    k_new_bisection(kappa, tau, epsilon, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 0.12;

    #[test]
    fn straight_known_values() {
        // kappa = 0: K_new = epsilon / tau, clipped to k_max for tau < 0.12 s.
        let k = k_new_bisection(0.0, 0.2, EPS, 1.0);
        assert!((k - 0.6).abs() < 1e-9, "{k}");
        for tau in [0.0, 0.01, 0.05, 0.1, 0.1199] {
            assert_eq!(k_new_bisection(0.0, tau, EPS, 1.0), 1.0, "tau {tau}");
        }
        for tau in [0.121, 0.2369, 0.5, 1.5, 30.0] {
            let k = k_new_bisection(0.0, tau, EPS, 1.0);
            assert!(
                ((k - EPS / tau) / (EPS / tau)).abs() < 2e-9,
                "tau {tau}: {k}"
            );
        }
    }

    #[test]
    fn curved_known_values() {
        // Independent reference: the printed formula bisected in Python (docs/GSM.md).
        for &(kap, tau, want) in &[
            (1.8573, 0.1, 0.5689),
            (1.8573, 0.2369, 0.2402),
            (11.5607, 0.21, 0.0492),
            (11.5607, 0.5869, 0.0176),
            (100.0, 0.2369, 0.0051),
        ] {
            let k = k_new_bisection(kap, tau, EPS, 1.0);
            assert!((k - want).abs() < 6e-5, "kappa {kap} tau {tau}: {k}");
        }
    }

    #[test]
    fn j_matches_printed_formula() {
        for &(k, kap, tau) in &[(0.5, 1.8573, 0.2369), (1.0, 11.5607, 0.3), (0.2, 50.0, 1.0)] {
            let t: f64 = k * kap * tau;
            let printed = ((2.0 - 2.0 * t.cos()) / (kap * kap) + t * t).sqrt();
            assert!((j_a_hat(k, kap, tau) - printed).abs() < 1e-12);
        }
        assert_eq!(j_a_hat(0.5, 0.0, 0.3), 0.15);
        // Continuous towards kappa = 0 (the printed form loses all digits there).
        assert!((j_a_hat(0.5, 1e-9, 0.3) - 0.15).abs() < 1e-15);
    }

    #[test]
    fn boundary_is_tight() {
        for &(kap, tau) in &[(1.8573, 0.2369), (11.5607, 0.21), (0.5, 0.7), (80.0, 0.05)] {
            let k = k_new_bisection(kap, tau, EPS, 1.0);
            assert!(k > 0.0 && k < 1.0);
            assert!(j_a_hat(k, kap, tau) <= EPS);
            assert!(j_a_hat(k * (1.0 + 2e-9), kap, tau) > EPS, "{kap} {tau}");
        }
    }

    #[test]
    fn free_gain_is_uncapped_k_new() {
        // K_new = min(k_max, k_free), and k_free * tau depends on kappa only.
        for &kap in &[0.0, 0.3, 1.8573, 11.5607, 60.0] {
            let s_ref = k_free(kap, 0.5, EPS) * 0.5;
            for &tau in &[0.001, 0.05, 0.12, 0.2369, 0.9, 1.5] {
                let f = k_free(kap, tau, EPS);
                assert!((f * tau - s_ref).abs() <= 2e-9 * s_ref, "{kap} {tau}");
                let k = k_new_bisection(kap, tau, EPS, 1.0);
                assert!((k - f.min(1.0)).abs() <= 2e-9, "{kap} {tau}: {k} vs {f}");
            }
        }
        assert!((k_free(0.0, 0.2, EPS) - 0.6).abs() < 1e-9);
        assert_eq!(k_free(1.0, 0.0, EPS), f64::INFINITY);
        assert_eq!(k_free(f64::NAN, 0.2, EPS), 0.0);
        // A huge tolerance still terminates with a feasible bracket.
        assert!(k_free(0.0, 0.2, 1e6).is_finite());
    }

    #[test]
    fn sign_and_guards() {
        let a = k_new_bisection(3.0, 0.3, EPS, 1.0);
        assert_eq!(k_new_bisection(-3.0, 0.3, EPS, 1.0), a);
        assert_eq!(k_new_bisection(3.0, -0.3, EPS, 1.0), a);
        assert_eq!(k_new_bisection(f64::NAN, 0.3, EPS, 1.0), 0.0);
        assert_eq!(k_new_bisection(f64::INFINITY, 0.3, EPS, 1.0), 0.0);
        assert_eq!(k_new_bisection(1.0, f64::NAN, EPS, 1.0), 0.0);
        assert_eq!(k_new_bisection(1.0, 0.3, f64::NAN, 1.0), 0.0);
        assert_eq!(k_new_bisection(1.0, 0.3, 0.0, 1.0), 0.0);
        assert_eq!(k_new_bisection(1.0, 0.3, f64::INFINITY, 1.0), 1.0);
        assert_eq!(k_new_bisection(1.0, 0.3, EPS, f64::INFINITY), 0.0);
        assert_eq!(k_new_bisection(1.0, 0.3, EPS, -1.0), 0.0);
        // Huge curvature: tiny but positive, still feasible.
        let k = k_new_bisection(1e12, 0.3, EPS, 1.0);
        assert!(k > 0.0 && j_a_hat(k, 1e12, 0.3) <= EPS);
    }

    #[test]
    fn j_nondecreasing_on_grid() {
        // J_A_hat(K) over K in [0, 1] for every kappa in [0, 100] and tau in [0, 1.5].
        for ik in 0..=100 {
            let kap = 100.0 * (ik as f64 / 100.0).powi(2);
            for it in 0..=30 {
                let tau = 1.5 * it as f64 / 30.0;
                let mut prev = 0.0;
                for s in 0..=1000 {
                    let j = j_a_hat(s as f64 / 1000.0, kap, tau);
                    assert!(j >= prev, "kappa {kap} tau {tau} K {s}");
                    prev = j;
                }
            }
        }
    }

    #[test]
    fn k_new_monotone_in_kappa_and_tau() {
        let mut prev_row: Vec<f64> = vec![f64::INFINITY; 40];
        for ik in 0..60 {
            let kap = 0.25 * ik as f64;
            let mut prev = f64::INFINITY;
            for (it, p) in prev_row.iter_mut().enumerate() {
                let tau = 0.04 * it as f64;
                let k = k_new_bisection(kap, tau, EPS, 1.0);
                assert!((0.0..=1.0).contains(&k));
                assert!(k <= prev * (1.0 + 1e-8) && k <= *p * (1.0 + 1e-8));
                prev = k;
                *p = k;
            }
        }
    }
}
