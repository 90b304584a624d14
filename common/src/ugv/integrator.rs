//! Exponential time-differencing RK4 (ETDRK4, Cox & Matthews 2002) for the UGV model.
//!
//! The model is `x' = Lambda x + N(x)` with `Lambda` diagonal: `-R/L` on the two currents
//! (stiff, 0.27 ms for Ana2) and 0 elsewhere. ETDRK4 integrates `Lambda` exactly through
//! the `phi_k(h Lambda)` functions; on the zero entries it reduces to the classical RK4.
//! [`advance`] tiles `dt` with sub-steps of at most `h_max <= 1 ms` (graded finer just
//! after a command change), so any `dt > 0` is integrated exactly to its end, without
//! allocation.
//!
//! Cost (the fleet runs a thousand of these in real time): each step evaluates `sin_cos`
//! of the heading once, at its start, and obtains the three stage headings from it by the
//! angle-addition formula with a Taylor series of the small turn (identical to `sin_cos`
//! within a few ulps; `etdrk4_matches_one_sin_cos_per_stage` checks 1e-12 on a run); and
//! [`WeightCache`] keeps the weights of recent step lengths, so the graded sequence after
//! a command change (the same lengths every time) costs no `exp` or series (bit-identical:
//! `cached_weights_give_bit_identical_trajectories`).

use super::dynamics::{Model, I_L, I_R, X};
use super::UgvState;

/// `phi_k(z) = sum_{n>=0} z^n/(n+k)!` for `k = 1, 2, 3` (`phi_1(z) = (e^z - 1)/z`, ...).
pub fn phi123(z: f64) -> (f64, f64, f64) {
    phi123_with_exp(z, z.exp())
}

/// [`phi123`] given `e = exp(z)`: Taylor series for `|z| < 1` (no cancellation), closed
/// forms otherwise.
fn phi123_with_exp(z: f64, e: f64) -> (f64, f64, f64) {
    if z.abs() < 1.0 {
        // phi_3 by its series (18 terms: error below 1/21! < 2e-20), then the recurrence
        // phi_k = 1/k! + z phi_{k+1}, which is stable for |z| < 1.
        let mut t = 1.0 / 6.0;
        let mut p3 = t;
        for n in 1..18 {
            t *= z / (n as f64 + 3.0);
            p3 += t;
        }
        let p2 = 0.5 + z * p3;
        let p1 = 1.0 + z * p2;
        (p1, p2, p3)
    } else {
        let p1 = (e - 1.0) / z;
        let p2 = (e - 1.0 - z) / (z * z);
        let p3 = (e - 1.0 - z - 0.5 * z * z) / (z * z * z);
        (p1, p2, p3)
    }
}

/// ETDRK4 weights for one eigenvalue and step length.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Weights {
    /// `e^{z/2}`, `e^z`.
    e_half: f64,
    e_full: f64,
    /// `(h/2) phi_1(z/2)`: stage weight.
    stage: f64,
    /// `h (phi_1 - 3 phi_2 + 4 phi_3)` on `N(u)`, `2 h (phi_2 - 2 phi_3)` on each of `N(a)`
    /// and `N(b)`, `h (4 phi_3 - phi_2)` on `N(c)`.
    f1: f64,
    f2: f64,
    f3: f64,
}

impl Weights {
    /// Weights for `z = lambda h`; one `exp` per call.
    fn new(lambda: f64, h: f64) -> Self {
        let z = lambda * h;
        let e_half = (0.5 * z).exp();
        let e_full = e_half * e_half;
        let (p1h, _, _) = phi123_with_exp(0.5 * z, e_half);
        let (p1, p2, p3) = phi123_with_exp(z, e_full);
        Self {
            e_half,
            e_full,
            stage: 0.5 * h * p1h,
            f1: h * (p1 - 3.0 * p2 + 4.0 * p3),
            f2: 2.0 * h * (p2 - 2.0 * p3),
            f3: h * (4.0 * p3 - p2),
        }
    }
}

/// Weights of recently used step lengths (for one model eigenvalue each), so that a
/// repeated step length costs no `exp` or series. Direct-mapped on the bits of `(lambda,
/// h)`; a hit returns exactly what [`Weights::new`] would.
#[derive(Debug, Clone, Default)]
pub struct WeightCache {
    slots: [Option<(u64, u64, Weights)>; CACHE_SLOTS],
}

const CACHE_SLOTS: usize = 16;

impl WeightCache {
    fn get(&mut self, lambda: f64, h: f64) -> Weights {
        let (kl, kh) = (lambda.to_bits(), h.to_bits());
        let mix = (kh ^ (kh >> 21) ^ kl.rotate_left(17)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let i = (mix >> 60) as usize % CACHE_SLOTS;
        match self.slots[i] {
            Some((l, hh, w)) if l == kl && hh == kh => w,
            _ => {
                let w = Weights::new(lambda, h);
                self.slots[i] = Some((kl, kh, w));
                w
            }
        }
    }
}

/// Largest turn (rad) between a step's start and a stage for which the stage's
/// `(sin, cos)` come from [`turn`]; larger turns call `sin_cos` (never reached by a
/// physical robot: 0.05 rad in half a millisecond).
const SMALL_TURN: f64 = 0.05;

/// `(sin, cos)` of `phi + delta` from `(sin phi, cos phi)` and a small `delta`: angle
/// addition with the Taylor series of `sin delta` and `cos delta - 1` (truncation below
/// 1e-21 for `|delta| <= SMALL_TURN`).
#[inline]
fn turn((s, c): (f64, f64), delta: f64) -> (f64, f64) {
    let d2 = delta * delta;
    let sd = delta
        * (1.0
            - d2 * (1.0 / 6.0)
                * (1.0
                    - d2 * (1.0 / 20.0) * (1.0 - d2 * (1.0 / 42.0) * (1.0 - d2 * (1.0 / 72.0)))));
    let cm1 = -d2
        * 0.5
        * (1.0
            - d2 * (1.0 / 12.0)
                * (1.0
                    - d2 * (1.0 / 30.0) * (1.0 - d2 * (1.0 / 56.0) * (1.0 - d2 * (1.0 / 90.0)))));
    (s + (s * cm1 + c * sd), c + (c * cm1 - s * sd))
}

/// `(sin, cos)` of the heading of stage `x`, given those of the step's start `u`.
#[inline]
fn stage_sin_cos(m: &Model, u_heading: f64, u_sc: (f64, f64), x: &X) -> (f64, f64) {
    let h = m.heading(x);
    let delta = h - u_heading;
    if delta.abs() <= SMALL_TURN {
        turn(u_sc, delta)
    } else {
        h.sin_cos()
    }
}

/// One ETDRK4 step of length `h`: the classical RK4 weights (`h/2`; `h/6, h/3, h/3, h/6`)
/// on the non-stiff components and the exponential weights `fast` on the two currents.
#[inline]
fn etdrk4(m: &Model, h: f64, fast: &Weights, u: &X) -> X {
    let (h2, h6, h3) = (0.5 * h, h / 6.0, h / 3.0);
    let phi_u = m.heading(u);
    let sc_u = phi_u.sin_cos();
    let nu = m.rhs_with(u, sc_u);
    let mut a = u + nu * h2;
    for k in [I_R, I_L] {
        a[k] = fast.e_half * u[k] + fast.stage * nu[k];
    }
    let na = m.rhs_with(&a, stage_sin_cos(m, phi_u, sc_u, &a));
    let mut b = u + na * h2;
    for k in [I_R, I_L] {
        b[k] = fast.e_half * u[k] + fast.stage * na[k];
    }
    let nb = m.rhs_with(&b, stage_sin_cos(m, phi_u, sc_u, &b));
    let mut c = a + (nb * 2.0 - nu) * h2;
    for k in [I_R, I_L] {
        c[k] = fast.e_half * a[k] + fast.stage * (2.0 * nb[k] - nu[k]);
    }
    let nc = m.rhs_with(&c, stage_sin_cos(m, phi_u, sc_u, &c));
    let mut out = u + (nu + nc) * h6 + (na + nb) * h3;
    for k in [I_R, I_L] {
        out[k] = fast.e_full * u[k] + fast.f1 * nu[k] + fast.f2 * (na[k] + nb[k]) + fast.f3 * nc[k];
    }
    out
}

/// Growth of the graded sub-step after a command change: `h = h_fine + GRADE * t_since`.
const GRADE: f64 = 0.5;

/// Advance `state` by `dt` seconds under `model` (`dt <= 0` or non-finite: no change).
///
/// `since_cmd` is the time (s) since the held command last changed; it is advanced by
/// `dt`. A command change makes the PI output jump, which knocks the currents off their
/// slow manifold; the fast transient (`e^{-t R/L}`) is exact in the current equation but
/// is felt by the wheel-speed equations, which ETDRK4 integrates like RK4. So right after
/// a change the sub-steps start at `h_fine = L/(4R)` and grow geometrically
/// (`h = h_fine + 0.5 t_since`, a ratio of about 1.5 per sub-step) up to `h_max`: about ten
/// extra sub-steps per command change. Elsewhere `dt` is split into `ceil(dt/h_max)`
/// equal sub-steps. Either way the sub-steps tile `dt` exactly.
pub fn advance(model: &Model, state: &mut UgvState, dt: f64, since_cmd: &mut f64) {
    advance_cached(model, state, dt, since_cmd, &mut WeightCache::default());
}

/// [`advance`], reusing (and filling) `cache` for the step weights; the result is
/// bit-identical to [`advance`].
pub fn advance_cached(
    model: &Model,
    state: &mut UgvState,
    dt: f64,
    since_cmd: &mut f64,
    cache: &mut WeightCache,
) {
    if !(dt > 0.0 && dt.is_finite()) {
        return;
    }
    let h_fine = (0.25 / -model.lambda).min(model.h_max);
    let h_fine = if h_fine > 0.0 { h_fine } else { model.h_max };
    let mut x = model.to_x(state);
    let mut rem = dt;
    // graded part, one sub-step at a time
    while rem > 0.0 {
        let h_allowed = h_fine + GRADE * since_cmd.max(0.0);
        if h_allowed >= model.h_max || h_allowed.is_nan() {
            break;
        }
        // no sliver left behind: the last two sub-steps split the rest evenly
        let h = if rem <= h_allowed {
            rem
        } else if rem < 2.0 * h_allowed {
            0.5 * rem
        } else {
            h_allowed
        };
        let fast = cache.get(model.lambda, h);
        x = etdrk4(model, h, &fast, &x);
        rem -= h;
        *since_cmd += h;
    }
    if rem > 0.0 {
        let n = (rem / model.h_max).ceil().max(1.0);
        let h = rem / n;
        let fast = cache.get(model.lambda, h);
        let mut k = 0.0;
        while k < n {
            x = etdrk4(model, h, &fast, &x);
            k += 1.0;
        }
        *since_cmd += rem;
    }
    *state = model.from_x(&x);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ugv::UgvParams;
    use proto::geom::Command;

    /// The step as first written: `rhs` (one `sin_cos`) at every stage. Test oracle only.
    fn etdrk4_reference(m: &Model, h: f64, fast: &Weights, u: &X) -> X {
        let (h2, h6, h3) = (0.5 * h, h / 6.0, h / 3.0);
        let nu = m.rhs(u);
        let mut a = u + nu * h2;
        for k in [I_R, I_L] {
            a[k] = fast.e_half * u[k] + fast.stage * nu[k];
        }
        let na = m.rhs(&a);
        let mut b = u + na * h2;
        for k in [I_R, I_L] {
            b[k] = fast.e_half * u[k] + fast.stage * na[k];
        }
        let nb = m.rhs(&b);
        let mut c = a + (nb * 2.0 - nu) * h2;
        for k in [I_R, I_L] {
            c[k] = fast.e_half * a[k] + fast.stage * (2.0 * nb[k] - nu[k]);
        }
        let nc = m.rhs(&c);
        let mut out = u + (nu + nc) * h6 + (na + nb) * h3;
        for k in [I_R, I_L] {
            out[k] =
                fast.e_full * u[k] + fast.f1 * nu[k] + fast.f2 * (na[k] + nb[k]) + fast.f3 * nc[k];
        }
        out
    }

    /// A command sequence that turns hard both ways and changes every 10 ms.
    fn command(k: usize) -> Command {
        let t = k as f64 * 0.01;
        Command {
            v: 0.2 + 0.15 * (1.3 * t).sin(),
            omega: 3.0 * (0.7 * t).sin() + if k.is_multiple_of(7) { -2.0 } else { 0.5 },
        }
    }

    #[test]
    fn etdrk4_matches_one_sin_cos_per_stage() {
        let p = UgvParams::ana2();
        let (mut x_new, mut x_ref) = (X::zeros(), X::zeros());
        let mut worst = 0.0f64;
        for k in 0..2000 {
            let m = Model::new(&p, 0.4, command(k), false);
            let h = if k.is_multiple_of(3) { 1e-4 } else { m.h_max };
            let w = Weights::new(m.lambda, h);
            for _ in 0..(0.01 / h).round() as usize {
                x_new = etdrk4(&m, h, &w, &x_new);
                x_ref = etdrk4_reference(&m, h, &w, &x_ref);
            }
            for i in 0..10 {
                let scale = 1.0f64.max(x_ref[i].abs());
                worst = worst.max((x_new[i] - x_ref[i]).abs() / scale);
            }
        }
        assert!(worst <= 1e-12, "largest difference {worst:e}");
        // the robot did turn (several radians), so the stage headings were exercised
        let m = Model::new(&p, 0.4, Command::STOP, false);
        assert!((m.heading(&x_ref) - 0.4).abs() > 1.0);
    }

    #[test]
    fn small_turn_formula_equals_sin_cos() {
        for &phi in &[0.0, 0.3, -2.0, 10.0, 1e3] {
            for &d in &[0.0, 1e-9, -3e-5, 1e-3, -0.02, SMALL_TURN] {
                let (s, c) = turn(f64::sin_cos(phi), d);
                let (s0, c0) = (phi + d).sin_cos();
                // the direct form rounds `phi + d` itself: up to half an ulp of phi
                let tol = 4e-16 + f64::EPSILON * phi.abs();
                assert!(
                    (s - s0).abs() < tol && (c - c0).abs() < tol,
                    "{phi} {d}: {s} {s0} {c} {c0}"
                );
            }
        }
    }

    #[test]
    fn cached_weights_give_bit_identical_trajectories() {
        let p = UgvParams::ana2();
        let mut fresh = UgvState::default();
        let mut cached = fresh;
        let (mut s1, mut s2) = (f64::INFINITY, f64::INFINITY);
        let mut cache = WeightCache::default();
        for k in 0..3000 {
            let m = Model::new(&p, 0.0, command(k / 2), false);
            if k.is_multiple_of(2) {
                (s1, s2) = (0.0, 0.0);
            }
            // uneven calls: a command arrival mid-period, then the tick
            let dt = if k.is_multiple_of(2) { 0.0037 } else { 0.0063 };
            advance(&m, &mut fresh, dt, &mut s1);
            advance_cached(&m, &mut cached, dt, &mut s2, &mut cache);
            assert_eq!(fresh, cached, "step {k}");
            assert_eq!(s1.to_bits(), s2.to_bits());
        }
        assert!(fresh.x.abs() + fresh.y.abs() > 0.5);
    }

    #[test]
    fn phi_functions_are_continuous_and_correct() {
        let closed = |z: f64| {
            let e = z.exp();
            (
                (e - 1.0) / z,
                (e - 1.0 - z) / (z * z),
                (e - 1.0 - z - 0.5 * z * z) / (z * z * z),
            )
        };
        // series branch against the closed forms where these are still accurate
        for &z in &[-0.999, -0.7, -0.3, 0.5, 0.9] {
            let (a, b) = (phi123(z), closed(z));
            assert!(
                (a.0 - b.0).abs() < 1e-14 && (a.1 - b.1).abs() < 1e-14,
                "z={z}"
            );
            assert!((a.2 - b.2).abs() < 1e-13, "z={z}");
        }
        // continuity across the branch switch
        let (a, b) = (phi123(-0.999_999_999), phi123(-1.000_000_001));
        assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9 && (a.2 - b.2).abs() < 1e-9);
        // closed-form branch satisfies the recurrences
        for &z in &[-1.0, -3.7, -50.0, 1.5] {
            let (p1, p2, p3) = phi123(z);
            assert!((p1 - (1.0 + z * p2)).abs() < 1e-13, "z={z}");
            assert!((p2 - (0.5 + z * p3)).abs() < 1e-13, "z={z}");
        }
        // tiny z: Taylor values
        let (p1, p2, p3) = phi123(-1e-12);
        assert!((p1 - 1.0).abs() < 1e-11 && (p2 - 0.5).abs() < 1e-12);
        assert!((p3 - 1.0 / 6.0).abs() < 1e-12);
        assert_eq!(phi123(0.0), (1.0, 0.5, phi123(0.0).2));
        assert!((phi123(0.0).2 - 1.0 / 6.0).abs() < 1e-16);
    }

    #[test]
    fn zero_eigenvalue_gives_classical_rk4_weights() {
        let h = 1e-3;
        let w = Weights::new(0.0, h);
        assert_eq!((w.e_half, w.e_full), (1.0, 1.0));
        for (got, want) in [
            (w.stage, h / 2.0),
            (w.f1, h / 6.0),
            (w.f2, h / 3.0),
            (w.f3, h / 6.0),
        ] {
            assert!((got - want).abs() < 1e-18, "{got} vs {want}");
        }
    }

    /// On a scalar linear ODE `x' = lambda x + c` the scheme is exact for any step.
    #[test]
    fn weights_are_exact_for_constant_forcing() {
        for &(lambda, h) in &[(-3700.0, 1e-3), (-3700.0, 1e-7), (-2.0, 0.5), (0.0, 0.3)] {
            let w = Weights::new(lambda, h);
            let (x0, c) = (0.7, 2.5);
            // with N constant, all stages see the same N
            let x1 = w.e_full * x0 + (w.f1 + 2.0 * w.f2 + w.f3) * c;
            let exact = if lambda == 0.0 {
                x0 + c * h
            } else {
                (x0 + c / lambda) * (lambda * h).exp() - c / lambda
            };
            assert!(
                (x1 - exact).abs() < 1e-12,
                "lambda={lambda} h={h}: {x1} vs {exact}"
            );
        }
    }
}
