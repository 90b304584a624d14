//! Costs of the dissertation's Chapter V (`docs/RESULTS.md`): `J1` (integral of the
//! distance to the path), `J2` (travel time) and their weighted sum `J`.
//!
//! `J1 = integral D(x(t), y(t)) dt` (m s) with `D` the exact shortest distance to the path
//! ([`Path::nearest`]), integrated with the trapezoidal rule over the positions given (exact
//! for `D` piecewise linear in time, e.g. a robot moving parallel to a straight path).
//! `J2 = tf - t0` (s). `J = w1 J1 + w2 J2` (dimensionless).
//!
//! `plant_core` accumulates them over a run ([`CostAccumulator`]).

use crate::path::Path;
use serde::{Deserialize, Serialize};

/// Weights of `J = w1 J1 + w2 J2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CostWeights {
    pub w1: f64,
    pub w2: f64,
}

impl CostWeights {
    /// Weights that make a baseline run with `(j1, j2)` score `J = 1` in equal halves.
    /// The baseline must have `j1 > 0` and `j2 > 0` (otherwise a weight is infinite).
    pub fn normalised_to(j1: f64, j2: f64) -> Self {
        Self {
            w1: 0.5 / j1,
            w2: 0.5 / j2,
        }
    }

    /// The dissertation's weights for its own path (Chapter V): `w1 = 8.8652`, `w2 = 0.0272`.
    pub fn dissertation() -> Self {
        Self {
            w1: 8.8652,
            w2: 0.0272,
        }
    }

    pub fn j(&self, j1: f64, j2: f64) -> f64 {
        self.w1 * j1 + self.w2 * j2
    }
}

/// Accumulates `J1` from ground-truth positions (trapezoidal rule over the samples given).
///
/// Samples whose time or position is not finite, or whose time is earlier than the previous
/// sample's, are ignored (they return `D = inf` / their distance without integrating).
#[derive(Debug, Clone, Default)]
pub struct CostAccumulator {
    t0: Option<f64>,
    last: Option<(f64, f64)>,
    j1: f64,
    max_distance: f64,
    samples: usize,
}

impl CostAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add the robot's true position at time `t` (non-decreasing). Returns `D`.
    pub fn handle_position(&mut self, t: f64, x: f64, y: f64, path: &Path) -> f64 {
        self.handle_distance(t, path.nearest(x, y).distance)
    }

    /// [`handle_position`](Self::handle_position) given the distance `D` to the path
    /// already found (by a caller that also needs the closest point). Returns `D`.
    pub fn handle_distance(&mut self, t: f64, dist: f64) -> f64 {
        if !t.is_finite() || !dist.is_finite() {
            return f64::INFINITY;
        }
        if let Some((t_prev, d_prev)) = self.last {
            if t < t_prev {
                return dist;
            }
            self.j1 += 0.5 * (dist + d_prev) * (t - t_prev);
        } else {
            self.t0 = Some(t);
        }
        self.last = Some((t, dist));
        self.max_distance = self.max_distance.max(dist);
        self.samples += 1;
        dist
    }

    /// `J1` so far (m s).
    pub fn j1(&self) -> f64 {
        self.j1
    }

    /// Time since the first position (s): `J2` when the last position is the arrival.
    pub fn elapsed(&self) -> f64 {
        match (self.t0, self.last) {
            (Some(t0), Some((t, _))) => t - t0,
            _ => 0.0,
        }
    }

    /// Largest `D` seen (m).
    pub fn max_distance(&self) -> f64 {
        self.max_distance
    }

    /// Mean distance `J1 / elapsed` (m); 0 before two samples.
    pub fn mean_distance(&self) -> f64 {
        let e = self.elapsed();
        if e > 0.0 {
            self.j1 / e
        } else {
            0.0
        }
    }

    /// Number of samples integrated.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Forget everything (new run).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallel_offset_gives_exact_j1() {
        let path = Path::straight(20.0).unwrap();
        let mut acc = CostAccumulator::new();
        // 0.1 m left of the path, 0.3 m/s, sampled every 10 ms for 10 s.
        for k in 0..=1000 {
            let t = 5.0 + k as f64 * 0.01;
            let d = acc.handle_position(t, 0.5 + 0.3 * (t - 5.0), 0.1, &path);
            assert!((d - 0.1).abs() < 1e-12);
        }
        assert!((acc.j1() - 1.0).abs() < 1e-9, "J1 = {}", acc.j1());
        assert!((acc.elapsed() - 10.0).abs() < 1e-9);
        assert!((acc.mean_distance() - 0.1).abs() < 1e-9);
        assert_eq!(acc.samples(), 1001);
    }

    #[test]
    fn trapezoid_is_exact_for_a_linear_drift() {
        // Distance grows linearly 0 -> 0.2 m over 4 s: J1 = 0.4 m s, any sampling.
        let path = Path::straight(10.0).unwrap();
        let mut acc = CostAccumulator::new();
        for &t in &[0.0, 0.3, 1.7, 2.0, 3.9, 4.0] {
            acc.handle_position(t, t, 0.05 * t, &path);
        }
        assert!((acc.j1() - 0.4).abs() < 1e-12);
        assert!((acc.max_distance() - 0.2).abs() < 1e-12);
    }

    #[test]
    fn bad_samples_are_ignored() {
        let path = Path::straight(10.0).unwrap();
        let mut acc = CostAccumulator::new();
        acc.handle_position(0.0, 0.0, 0.1, &path);
        acc.handle_position(1.0, 1.0, 0.1, &path);
        assert!(acc.handle_position(2.0, f64::NAN, 0.1, &path).is_infinite());
        acc.handle_position(0.5, 1.0, 5.0, &path); // time went backwards
        acc.handle_position(f64::INFINITY, 1.0, 0.1, &path);
        assert!((acc.j1() - 0.1).abs() < 1e-12);
        assert!((acc.elapsed() - 1.0).abs() < 1e-12);
        acc.reset();
        assert_eq!(acc.j1(), 0.0);
        assert_eq!(acc.elapsed(), 0.0);
    }

    #[test]
    fn weights_normalise_a_baseline_to_one_in_equal_halves() {
        let w = CostWeights::normalised_to(0.0564, 18.3654);
        assert!((w.j(0.0564, 18.3654) - 1.0).abs() < 1e-12);
        assert!((w.w1 * 0.0564 - 0.5).abs() < 1e-12);
        assert!((w.w2 * 18.3654 - 0.5).abs() < 1e-12);
        // The dissertation's published weights come from its baseline run.
        assert!((w.w1 - 8.8652).abs() < 1e-3 && (w.w2 - 0.0272).abs() < 1e-4);
        let d = CostWeights::dissertation();
        // Its published row "iSpace delay, no GSM": J = 6.12.
        assert!((d.j(0.6022, 28.7812) - 6.12).abs() < 0.01);
    }
}
