//! Precomputed gain tables for the GS (dissertation Chapter V and Appendix C;
//! `docs/GSM.md`): the 2-D `K_new(kappa, tau)` table and the two 1-D variants, with
//! (bi)linear interpolation; plus [`GainSchedule`], the one object the middleware queries
//! whatever the chosen [`GainTable`].
//!
//! What is stored: at each knot, the uncapped gain [`k_free`] (bisection on
//! `J_A_hat <= epsilon` without the top-speed bound); a lookup interpolates it and then
//! caps it, `K_new = min(k_max, interpolated)`. At every knot this is exactly the
//! bisection `K_new`. Interpolating the capped value instead would smear the kink where
//! `K_new` meets `k_max` over a whole cell (errors of a quarter of the cell's relative
//! width); the uncapped gain `S(kappa)/tau` is smooth, so the error is second order.
//!
//! Grids (see `docs/GSM.md`):
//! * `kappa` (1/m): `[0, KAPPA_MAX = 100]` (well beyond `1/b1 = 11.5607`), knots uniform in
//!   `asinh(kappa)`: evenly spaced near 0, geometric for large `kappa` (where
//!   `K_new ~ 1/kappa`). `|kappa| > KAPPA_MAX` is clamped to `KAPPA_MAX` (radius < 1 cm:
//!   the robot is turning on the spot; `K_new(100, 0.24 s)` is 5 mm/s).
//! * `tau` (s): geometric on `[tau_lo, TAU_MAX = 1.5]`. Below `tau_lo` the answer is
//!   exactly `k_max` (`tau_lo` is chosen so, see [`tau_lo_for`]). Delays beyond `TAU_MAX`
//!   fall back to exact bisection (with the clamped `kappa`).
//!
//! The 2-D table uses a 2 % ratio in `tau` and 0.02 steps in `asinh(kappa)`; the 1-D
//! tables use four times finer spacing (they are small).
//!
//! Cost: `k_free(kappa, tau) = S(kappa) / tau` ([`arc`]), so the 2-D table needs one
//! bisection per `kappa` knot (266), not one per knot (98 686): ~0.5 ms instead of
//! ~140 ms, which had dominated the start-up of every `ispace sim` process.

use super::gs::{k_free, k_new_bisection};
use super::GainTable;

/// Largest tabulated `|kappa|` (1/m); larger values are clamped to it.
pub const KAPPA_MAX: f64 = 100.0;
/// Largest tabulated delay (s); larger delays use exact bisection.
pub const TAU_MAX: f64 = 1.5;
/// First `tau` knot (s), unless `epsilon`/`k_max` need a smaller one.
pub const TAU_LO: f64 = 1e-3;
/// Floor for the first `tau` knot (s).
const TAU_LO_FLOOR: f64 = 1e-9;
/// Stored uncapped gains are limited to this (finite, so interpolation never sees inf).
const STORE_CAP: f64 = 1e300;

/// 2-D grid: ratio of consecutive `tau` knots and step in `asinh(kappa)`.
pub const TAU_RATIO_2D: f64 = 1.02;
pub const ASINH_STEP_2D: f64 = 0.02;
/// 1-D grids: the same, finer.
pub const TAU_RATIO_1D: f64 = 1.005;
pub const ASINH_STEP_1D: f64 = 0.005;

/// `kappa` knots: `sinh` of an even grid in `asinh` on `[0, KAPPA_MAX]`.
fn kappa_grid(step: f64) -> Vec<f64> {
    let u_max = KAPPA_MAX.asinh();
    let n = ((u_max / step).ceil() as usize).max(1);
    let mut g: Vec<f64> = (0..=n)
        .map(|i| (u_max * i as f64 / n as f64).sinh())
        .collect();
    if let Some(last) = g.last_mut() {
        *last = KAPPA_MAX;
    }
    g
}

/// A delay below which `K_new(kappa, tau) = k_max` for every `|kappa| <= kappa_bound`:
/// `J_A_hat <= K tau sqrt(1 + kappa^2)`, so `K_new = k_max` whenever
/// `tau <= epsilon / (k_max sqrt(1 + kappa^2))`; 10 % margin, at most [`TAU_LO`].
pub fn tau_lo_for(kappa_bound: f64, epsilon: f64, k_max: f64) -> f64 {
    let t = 0.9 * epsilon / (k_max * kappa_bound.hypot(1.0));
    let t = if t.is_finite() && t > 0.0 {
        t.min(TAU_LO)
    } else {
        TAU_LO
    };
    if t > TAU_LO_FLOOR {
        t
    } else {
        TAU_LO_FLOOR
    }
}

/// `tau` knots: geometric from `tau_lo` to exactly `TAU_MAX`, ratio at most `ratio`.
fn tau_grid(tau_lo: f64, ratio: f64) -> Vec<f64> {
    let span = (TAU_MAX / tau_lo).ln();
    let n = ((span / ratio.ln()).ceil() as usize).max(1);
    let mut g: Vec<f64> = (0..=n)
        .map(|i| tau_lo * (span * i as f64 / n as f64).exp())
        .collect();
    if let Some(first) = g.first_mut() {
        *first = tau_lo;
    }
    if let Some(last) = g.last_mut() {
        *last = TAU_MAX;
    }
    g
}

/// Segment of a sorted grid containing `x` (clamped to the grid) and the fractional
/// position within it.
fn locate(grid: &[f64], x: f64) -> (usize, f64) {
    let n = grid.len();
    if n < 2 {
        return (0, 0.0);
    }
    let i = grid
        .partition_point(|g| *g <= x)
        .saturating_sub(1)
        .min(n - 2);
    let (a, b) = (grid[i], grid[i + 1]);
    let t = if b > a {
        ((x - a) / (b - a)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (i, t)
}

/// Uncapped gain at one knot, kept finite for interpolation.
fn knot(kappa: f64, tau: f64, epsilon: f64) -> f64 {
    k_free(kappa, tau, epsilon).min(STORE_CAP)
}

/// `S(kappa)` (m): the arc length at which `J_A_hat = epsilon`, i.e. `k_free` at
/// `tau = 1 s`. `k_free(kappa, tau) = S(kappa) / tau` because `J_A_hat` depends on `K`
/// and `tau` only through `s = K tau`: one bisection per `kappa` instead of one per knot.
/// The bisection runs in `s` exactly as `k_free`'s runs in `K = s / tau`, so `S / tau`
/// agrees with `k_free(kappa, tau)` to rounding, but on the `kappa = 0` row, where
/// `S / tau = epsilon / tau` is exact and `k_free` within its bisection tolerance.
fn arc(kappa: f64, epsilon: f64) -> f64 {
    k_free(kappa, 1.0, epsilon)
}

/// A 1-D table `y(x)` with linear interpolation, clamped at both ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1d {
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
}

impl Table1d {
    /// Interpolated value at `x` (clamped to the knot range).
    pub fn eval(&self, x: f64) -> f64 {
        let (i, t) = locate(&self.xs, x);
        match (self.ys.get(i), self.ys.get(i + 1)) {
            (Some(a), Some(b)) => a + t * (b - a),
            (Some(a), None) => *a,
            _ => 0.0,
        }
    }
}

/// A 2-D table of the uncapped gain over `(kappa, tau)`, bilinear. The knot values are
/// separable, `k_free(kappa[i], tau[j]) = s[i] / tau[j]`, so only one arc length per
/// `kappa` row is stored and each knot value is formed on lookup.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2d {
    pub kappa: Vec<f64>,
    pub tau: Vec<f64>,
    /// `s[i] = S(kappa[i])` (m), the arc length at which `J_A_hat = epsilon`.
    pub s: Vec<f64>,
}

impl Table2d {
    /// Tabulate for the given tolerance and top speed (the latter sets the `tau` range).
    pub fn build(epsilon: f64, k_max: f64) -> Self {
        let kappa = kappa_grid(ASINH_STEP_2D);
        let tau = tau_grid(tau_lo_for(KAPPA_MAX, epsilon, k_max), TAU_RATIO_2D);
        let s = kappa.iter().map(|&kap| arc(kap, epsilon)).collect();
        Self { kappa, tau, s }
    }

    /// The stored value at knot `(i, j)`: `k_free(kappa[i], tau[j])`, kept finite.
    fn knot(&self, i: usize, j: usize) -> f64 {
        match (self.s.get(i), self.tau.get(j)) {
            (Some(s), Some(t)) => (s / t).min(STORE_CAP),
            _ => 0.0,
        }
    }

    /// Number of knots of the grid.
    pub fn knots(&self) -> usize {
        self.kappa.len() * self.tau.len()
    }

    /// Bilinear interpolation at `(kappa, tau)`, both clamped to the grid.
    pub fn eval(&self, kappa: f64, tau: f64) -> f64 {
        let (i, u) = locate(&self.kappa, kappa);
        let (j, v) = locate(&self.tau, tau);
        let at = |a: usize, b: usize| self.knot(a, b);
        let lo = at(i, j) + v * (at(i, j + 1) - at(i, j));
        let hi = at(i + 1, j) + v * (at(i + 1, j + 1) - at(i + 1, j));
        lo + u * (hi - lo)
    }
}

/// How a [`GainSchedule`] answers `K_new`.
#[derive(Debug, Clone, PartialEq)]
enum Law {
    Bisection,
    /// Table over `(kappa, tau)`; `k_max` below the first `tau` knot.
    TwoD(Table2d),
    /// Over `tau`, at the fixed curvature.
    KappaFixed(f64, Table1d),
    /// Over `kappa`, at the fixed delay (the measured delay is ignored).
    TauFixed(Table1d),
}

/// The GS law chosen by a [`GainTable`], precomputed once for `(epsilon, k_max)`.
#[derive(Debug, Clone, PartialEq)]
pub struct GainSchedule {
    table: GainTable,
    epsilon: f64,
    k_max: f64,
    law: Law,
}

impl GainSchedule {
    /// Whether this is the schedule of `table` for `(epsilon, k_max)`.
    pub fn is_for(&self, table: &GainTable, epsilon: f64, k_max: f64) -> bool {
        self.table == *table
            && self.epsilon.to_bits() == epsilon.to_bits()
            && self.k_max.to_bits() == k_max.to_bits()
    }

    /// Precompute the table `table` names (nothing to do for [`GainTable::Bisection`]).
    pub fn new(table: &GainTable, epsilon: f64, k_max: f64) -> Self {
        let law = match *table {
            GainTable::Bisection => Law::Bisection,
            GainTable::TwoD => Law::TwoD(Table2d::build(epsilon, k_max)),
            GainTable::KappaFixed(kap) => {
                let kap = kap.abs();
                let xs = tau_grid(tau_lo_for(kap, epsilon, k_max), TAU_RATIO_1D);
                let s = arc(kap, epsilon);
                let ys = xs.iter().map(|&t| (s / t).min(STORE_CAP)).collect();
                Law::KappaFixed(kap, Table1d { xs, ys })
            }
            GainTable::TauFixed(tau) => {
                let xs = kappa_grid(ASINH_STEP_1D);
                let ys = xs.iter().map(|&k| knot(k, tau, epsilon)).collect();
                Law::TauFixed(Table1d { xs, ys })
            }
        };
        Self {
            table: table.clone(),
            epsilon,
            k_max,
            law,
        }
    }

    /// `K_new` (m/s) for curvature `kappa` (1/m) and delay `tau` (s), signs ignored, in
    /// `[0, k_max]`. NaN inputs or an invalid `epsilon`/`k_max` give 0 (stop), never NaN.
    /// For the 1-D variants the fixed coordinate replaces the argument.
    pub fn k_new(&self, kappa: f64, tau: f64) -> f64 {
        let k_max = self.k_max;
        let valid = k_max.is_finite() && k_max > 0.0 && self.epsilon > 0.0;
        if !valid || kappa.is_nan() || tau.is_nan() {
            return 0.0;
        }
        let (kappa, tau) = (kappa.abs(), tau.abs());
        let clamped = kappa.min(KAPPA_MAX);
        let exact = |kap: f64| k_new_bisection(kap, tau, self.epsilon, k_max);
        let free = match &self.law {
            Law::Bisection => return exact(kappa),
            Law::TwoD(_) | Law::KappaFixed(..) if tau > TAU_MAX => {
                return match &self.law {
                    Law::KappaFixed(kap, _) => exact(*kap),
                    _ => exact(clamped),
                }
            }
            Law::TwoD(t) if tau < t.tau.first().copied().unwrap_or(0.0) => k_max,
            Law::TwoD(t) => t.eval(clamped, tau),
            Law::KappaFixed(_, t) if tau < t.xs.first().copied().unwrap_or(0.0) => k_max,
            Law::KappaFixed(_, t) => t.eval(tau),
            Law::TauFixed(t) => t.eval(clamped),
        };
        if free.is_nan() {
            0.0
        } else {
            free.clamp(0.0, k_max)
        }
    }

    /// The table variant this schedule implements.
    pub fn table(&self) -> &GainTable {
        &self.table
    }

    /// Tolerance epsilon (m) the table was built for.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// Top speed (m/s) the table was built for.
    pub fn k_max(&self) -> f64 {
        self.k_max
    }

    /// Number of table knots (0 for bisection).
    pub fn knots(&self) -> usize {
        match &self.law {
            Law::Bisection => 0,
            Law::TwoD(t) => t.knots(),
            Law::KappaFixed(_, t) | Law::TauFixed(t) => t.ys.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gsm::gs::BISECTION_REL_TOL;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const EPS: f64 = 0.12;

    /// Max absolute and relative error of `s` against bisection at random points.
    fn agreement(s: &GainSchedule, seed: u64, n: usize) -> (f64, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut max_abs, mut max_rel) = (0.0_f64, 0.0_f64);
        for _ in 0..n {
            // Half the points where the path lives (|kappa| <= 1/b1 + margin).
            let kap = if rng.gen_bool(0.5) {
                rng.gen_range(0.0..12.0)
            } else {
                rng.gen_range(0.0..KAPPA_MAX)
            };
            let tau = rng.gen_range(0.0..TAU_MAX);
            let (kq, tq) = match s.table() {
                GainTable::KappaFixed(k) => (*k, tau),
                GainTable::TauFixed(t) => (kap, *t),
                _ => (kap, tau),
            };
            let exact = k_new_bisection(kq, tq, s.epsilon(), s.k_max());
            let got = s.k_new(kap, tau);
            assert!((0.0..=s.k_max()).contains(&got));
            let e = (got - exact).abs();
            max_abs = max_abs.max(e);
            if exact > 0.0 {
                max_rel = max_rel.max(e / exact);
            }
        }
        (max_abs, max_rel)
    }

    #[test]
    fn two_d_table_matches_bisection() {
        let s = GainSchedule::new(&GainTable::TwoD, EPS, 1.0);
        let (a, r) = agreement(&s, 20240607, 200_000);
        eprintln!(
            "2-D table: {} knots, max |table - bisection| = {a:.3e} m/s, max rel = {r:.3e}",
            s.knots()
        );
        assert!(a <= 1e-3 && r <= 5e-3, "abs {a} rel {r}");
    }

    #[test]
    fn two_d_table_other_law_parameters() {
        // A different epsilon / top speed moves tau_lo; agreement must hold too.
        let s = GainSchedule::new(&GainTable::TwoD, 0.05, 2.0);
        let (a, r) = agreement(&s, 11, 20_000);
        assert!(a <= 2e-3 && r <= 5e-3, "abs {a} rel {r}");
    }

    #[test]
    fn one_d_tables_match_bisection() {
        let tables = [
            GainTable::KappaFixed(0.0),
            GainTable::KappaFixed(1.8573),
            GainTable::KappaFixed(11.5607),
            GainTable::KappaFixed(1000.0),
            GainTable::TauFixed(0.0),
            GainTable::TauFixed(0.05),
            GainTable::TauFixed(0.21),
            GainTable::TauFixed(0.2369),
            GainTable::TauFixed(0.281),
        ];
        for (i, t) in tables.iter().enumerate() {
            let s = GainSchedule::new(t, EPS, 1.0);
            let (a, r) = agreement(&s, 100 + i as u64, 20_000);
            eprintln!(
                "1-D {t}: {} knots, max abs {a:.3e} m/s, rel {r:.3e}",
                s.knots()
            );
            assert!(a <= 1e-4 && r <= 1e-3, "{t}: abs {a} rel {r}");
        }
    }

    #[test]
    fn exact_at_knots() {
        let s = GainSchedule::new(&GainTable::TwoD, EPS, 1.0);
        let Law::TwoD(t) = &s.law else {
            panic!("not a 2-D law")
        };
        for i in (0..t.kappa.len()).step_by(7) {
            for j in (0..t.tau.len()).step_by(5) {
                let (kap, tau) = (t.kappa[i], t.tau[j]);
                let e = (s.k_new(kap, tau) - k_new_bisection(kap, tau, EPS, 1.0)).abs();
                assert!(e < 1e-8, "kappa {kap} tau {tau}: {e}");
            }
        }
    }

    #[test]
    fn separable_knots_match_per_knot_bisection() {
        // `S(kappa) / tau` against the per-knot `k_free` bisection it replaces: equal to
        // rounding, except on the `kappa = 0` row, where the per-knot bisection's first
        // midpoint is the exact boundary `epsilon / tau` and rounding of `K tau` decides
        // it (an error of up to one bisection tolerance, 1e-9, there; `S / tau` is exact).
        for (eps, k_max) in [(EPS, 1.0), (0.05, 2.0)] {
            let t = Table2d::build(eps, k_max);
            for i in (0..t.kappa.len()).step_by(3) {
                for j in (0..t.tau.len()).step_by(2) {
                    let (kap, tau) = (t.kappa[i], t.tau[j]);
                    let per_knot = knot(kap, tau, eps);
                    let rel = ((t.knot(i, j) - per_knot) / per_knot).abs();
                    let tol = if kap == 0.0 {
                        2.0 * BISECTION_REL_TOL
                    } else {
                        1e-14
                    };
                    assert!(rel <= tol, "kappa {kap} tau {tau}: rel {rel:e}");
                }
            }
            let straight = t.knot(0, t.tau.len() / 2);
            assert_eq!(straight, eps / t.tau[t.tau.len() / 2]);
        }
    }

    #[test]
    fn known_values_and_edges() {
        let s = GainSchedule::new(&GainTable::TwoD, EPS, 1.0);
        assert!((s.k_new(0.0, 0.2) - 0.6).abs() < 1e-4);
        assert_eq!(s.k_new(0.0, 0.1), 1.0);
        assert_eq!(s.k_new(50.0, 0.0), 1.0);
        assert_eq!(s.k_new(-2.0, -0.3), s.k_new(2.0, 0.3));
        // kappa beyond the grid clamps.
        assert_eq!(s.k_new(500.0, 0.3), s.k_new(KAPPA_MAX, 0.3));
        assert_eq!(s.k_new(f64::INFINITY, 0.3), s.k_new(KAPPA_MAX, 0.3));
        // tau beyond the grid is exact, and continuous at the edge.
        assert_eq!(s.k_new(3.0, 2.0), k_new_bisection(3.0, 2.0, EPS, 1.0));
        let (a, b) = (s.k_new(3.0, TAU_MAX), s.k_new(3.0, TAU_MAX * (1.0 + 1e-12)));
        assert!((a - b).abs() < 1e-6);
        assert_eq!(s.k_new(3.0, f64::INFINITY), 0.0);
        assert_eq!(s.k_new(f64::NAN, 0.3), 0.0);
        assert_eq!(s.k_new(1.0, f64::NAN), 0.0);
        // Invalid law parameters: stop.
        let bad = GainSchedule::new(&GainTable::TwoD, f64::NAN, 1.0);
        assert_eq!(bad.k_new(0.0, 0.0), 0.0);
    }

    #[test]
    fn one_d_tables_ignore_the_fixed_coordinate() {
        let kf = GainSchedule::new(&GainTable::KappaFixed(1.8573), EPS, 1.0);
        assert_eq!(kf.k_new(0.0, 0.3), kf.k_new(40.0, 0.3));
        let tf = GainSchedule::new(&GainTable::TauFixed(0.2369), EPS, 1.0);
        assert_eq!(tf.k_new(2.0, 0.0), tf.k_new(2.0, 1.0));
        assert!((tf.k_new(0.0, 0.9) - EPS / 0.2369).abs() < 1e-6);
        let bis = GainSchedule::new(&GainTable::Bisection, EPS, 1.0);
        assert_eq!(bis.knots(), 0);
        assert_eq!(bis.k_new(500.0, 0.3), k_new_bisection(500.0, 0.3, EPS, 1.0));
    }
}
