//! Chapter II's Accumulated-Effect (AE) method (`docs/EXPERIMENTS.md`): tune a
//! geometric tracker's look-ahead `d0` on a circle of radius `R_path` with a discrete
//! state transition, before the tracker goes on a network.
//!
//! Geometry (an exact world-frame version of Chapter II's relative-coordinate map): the
//! circle is centred at the origin, the robot runs counter-clockwise. One step of the map
//! `x_b(i+1) = f_b(x_b(i), d0, R_path, s_UGV)` is one decision of the tracker itself
//! (`common::tracker`, the controller's own law, not a copy of it): the path is the circle,
//! re-anchored each period at the robot's projection, and the tracker's navigation picks
//! the point of the circle at its look-ahead distance ahead; no such point (the robot is
//! farther than the look-ahead from the path) rejects this `d0`. The tracker's command
//! gives the curvature and the fraction of `s` moved (its speed over its nominal speed:
//! QC's `1 / (1 + |A|)`, with this period's `A`), and the robot moves along that arc. The
//! state `x_b` = [signed distance to the circle (outside > 0), heading] is read off; it is
//! the map's whole state: the look-ahead is the parameter `d0` in every period (for QC the
//! look-ahead its law `d0 = d_max / (1 + beta |A|)`, dissertation Eqn. 1, gives on this
//! circle, where `A = 1/(2 R_path)`; the law's `d_max`, `beta`, `d_min` are what the table
//! is fitted to, [`fit_dmax_beta`]).
//!
//! `d0*` for `(R_path, s)`, among the candidates ([`candidates`], any length, shorter than
//! the step included). On the ideal map: those whose fixed point `x_b* = f_b(x_b*)`
//! (Newton's method from the tangent state on the circle) has `|x_b*| <= epsilon_e`, where
//! `d0` is admissible at and around `x_b*`, and which attracts; the one that converges
//! fastest, i.e. whose contraction per period near `x_b*` ([`Trial::rate`], the spectral
//! radius of the map's Jacobian there) is smallest: the fewest steps to settle into a band
//! as the band shrinks, with no band, no start state and no ties. The grid's minimum is
//! refined between its two neighbours ([`best_d0_lag`]). With a [`Lag`] the state also
//! holds the speeds, whose own lag is a mode no look-ahead changes (PP, VP), so the
//! lagged map ranks by the steps to settle (to within [`SETTLE_FRACTION`] of the start
//! offset from `x_b*`, for good, counted fractionally) from the start state
//! ([`START_FRACTION`] of `s` outside the circle, tangent heading, at rest), among the
//! candidates never rejected on the way; see [`trial_lag`].
//! VP's `d0*` is for a fixed gain `k` (the caller's).

pub use crate::analysis::ae_fit::{fit_dmax_beta, DmaxBeta};
use crate::analysis::ae_lag::{advance, Lag, Speeds};
use crate::path::{Path, Segment};
use crate::tracker::{
    PpParams, PurePursuit, QcParams, QuadraticCurve, Tracker, TrackerOutput, VectorPursuit,
    VpParams,
};
use proto::geom::Pose;
use serde::Serialize;
use std::f64::consts::{FRAC_PI_2, TAU};

/// Start state: this fraction of the step `s` outside the circle, heading along the tangent.
pub const START_FRACTION: f64 = 0.1;
/// Converged when within this fraction of the start offset of the steady state.
pub const SETTLE_FRACTION: f64 = 0.02;
/// Steps simulated per candidate, at most.
pub const MAX_STEPS: usize = 2000;
/// A run whose state has moved by less than [`STILL`] times the tolerance per step for
/// this many steps has reached its steady state.
const STILL_STEPS: usize = 20;
const STILL: f64 = 1e-4;
/// Central-difference step of the map's Jacobian (m for the distance, rad for the heading).
const JACOBIAN_STEP: f64 = 1e-7;
/// Newton iterations of [`Map::fixed_point`] at most.
const NEWTON_STEPS: usize = 50;
/// Golden-section iterations refining the ideal map's `d0*` between its grid neighbours.
const REFINE_STEPS: usize = 40;

/// The tracker whose look-ahead is tuned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Algorithm {
    Pp,
    /// Quadratic Curve: the look-ahead `d0` held, its speed law `1/(1 + |A|)` per period.
    Qc,
    /// Vector Pursuit with gain `k`.
    Vp {
        k: f64,
    },
}

impl Algorithm {
    pub fn is_qc(&self) -> bool {
        matches!(self, Algorithm::Qc)
    }
}

/// What one `d0` does on one circle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trial {
    pub d0: f64,
    /// Steady-state signed distance (m): the ideal map's fixed point where it has one,
    /// else where the run settled; NaN if neither.
    pub steady: f64,
    /// Steps to settle, `None` if it never did.
    pub steps: Option<usize>,
    /// Steps to settle counted fractionally (the lagged map's ranking; infinite if it
    /// never did).
    pub rank: f64,
    /// Ideal map: the spectral radius of the map's Jacobian at its fixed point, the
    /// contraction of the error per period near it (the ranking); infinite when there is
    /// no fixed point (a limit cycle) and on the lagged map.
    pub rate: f64,
    /// The run from the start state met a state where `d0` is not admissible.
    pub rejected: bool,
}

impl Trial {
    fn failed(d0: f64, rejected: bool) -> Self {
        Trial {
            d0,
            steady: f64::NAN,
            steps: None,
            rank: f64::INFINITY,
            rate: f64::INFINITY,
            rejected,
        }
    }

    /// The run from the start state settled within `eps_e` of the circle, never
    /// rejected (the lagged map's condition).
    fn qualifies(&self, eps_e: f64) -> bool {
        !self.rejected && self.steps.is_some() && self.steady.abs() <= eps_e
    }

    /// The ideal map's fixed point is within `eps_e` of the circle and attracts
    /// (`rate < 1`), `d0` admissible there and around it.
    fn contracts(&self, eps_e: f64) -> bool {
        self.rate < 1.0 && self.steady.abs() <= eps_e
    }
}

/// The map's path: the whole circle of radius `r`, from `(r, 0)` counter-clockwise.
fn circle(r: f64) -> Option<Path> {
    Path::from_segments(
        "circle",
        Pose::new(r, 0.0, FRAC_PI_2),
        vec![Segment::Arc {
            curvature: 1.0 / r,
            length: TAU * r,
        }],
    )
    .ok()
}

/// One decision of the tracker with look-ahead `d0` for the robot at `pose` (the circle
/// anchored at the robot's projection). Returns the curvature and the fraction of the
/// nominal step moved.
fn decide(alg: Algorithm, d0: f64, pose: Pose, path: &Path) -> (f64, f64) {
    let out: TrackerOutput = match alg {
        Algorithm::Pp => PurePursuit::new(PpParams { d0, speed: 1.0 }).compute(pose, path),
        Algorithm::Vp { k } => {
            VectorPursuit::new(VpParams { d0, speed: 1.0, k }).compute(pose, path)
        }
        // The law with its look-ahead held at d0 (beta 0, d_max = d_min = d0).
        Algorithm::Qc => QuadraticCurve::new(QcParams {
            alpha: 1.0,
            d_max: d0,
            d_min: d0,
            beta: 0.0,
        })
        .compute(pose, path),
    };
    (out.curvature, out.cmd.v)
}

/// The robot's world pose `(x, y, phi)`.
type World = (f64, f64, f64);

/// One map `f_b(., d0, R_path, s_UGV)`: the tracker, its look-ahead, the circle and the
/// step.
struct Map {
    alg: Algorithm,
    path: Path,
    r_path: f64,
    s: f64,
    d0: f64,
}

impl Map {
    fn new(alg: Algorithm, r_path: f64, s: f64, d0: f64) -> Option<Self> {
        Some(Map {
            alg,
            path: circle(r_path)?,
            r_path,
            s,
            d0,
        })
    }

    /// The period's curvature and distance for the robot at `w`, `None` when `d0` is
    /// rejected there: no reference point, or a step that reaches it within one period.
    fn command(&self, w: World) -> Option<(f64, f64)> {
        let (x, y, phi) = w;
        reference(self.r_path, x, y, self.d0)?;
        // The robot in the frame where its projection on the circle is the path's start.
        let pose = Pose::new(x.hypot(y), 0.0, phi - y.atan2(x));
        let (kappa, frac) = decide(self.alg, self.d0, pose, &self.path);
        let step = self.s * frac;
        (step < self.d0).then_some((kappa, step))
    }

    /// One step of the ideal map from the state `xb` (by symmetry, at the circle's
    /// start); `None` when `d0` is rejected there.
    fn step(&self, xb: [f64; 2]) -> Option<[f64; 2]> {
        let w = (self.r_path + xb[0], 0.0, FRAC_PI_2 + xb[1]);
        let (kappa, step) = self.command(w)?;
        Some(state(arc(w, kappa, step), self.r_path))
    }

    /// The ideal map's Jacobian at `xb` (central differences); `None` if a neighbouring
    /// state is rejected.
    fn jacobian(&self, xb: [f64; 2]) -> Option<[[f64; 2]; 2]> {
        let mut j = [[0.0; 2]; 2];
        for col in 0..2 {
            let (mut up, mut down) = (xb, xb);
            up[col] += JACOBIAN_STEP;
            down[col] -= JACOBIAN_STEP;
            let (fu, fd) = (self.step(up)?, self.step(down)?);
            for row in 0..2 {
                j[row][col] = (fu[row] - fd[row]) / (2.0 * JACOBIAN_STEP);
            }
        }
        Some(j)
    }

    /// The ideal map's fixed point `x_b* = f_b(x_b*)` by Newton's method from `start`,
    /// and the spectral radius of the Jacobian there; `None` when Newton leaves the states
    /// where `d0` is admissible (a reference point the robot does not reach within the
    /// period) or does not converge.
    fn fixed_point(&self, start: [f64; 2]) -> Option<([f64; 2], f64)> {
        let mut x = start;
        for _ in 0..NEWTON_STEPS {
            let f = self.step(x)?;
            let g = [f[0] - x[0], f[1] - x[1]];
            let j = self.jacobian(x)?;
            if g[0].abs() < 1e-13 && g[1].abs() < 1e-12 {
                return Some((x, spectral_radius(j)));
            }
            // (J - I) dx = g.
            let m = [[j[0][0] - 1.0, j[0][1]], [j[1][0], j[1][1] - 1.0]];
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            if det.abs() < 1e-300 || !det.is_finite() {
                return None;
            }
            x[0] -= (m[1][1] * g[0] - m[0][1] * g[1]) / det;
            x[1] -= (-m[1][0] * g[0] + m[0][0] * g[1]) / det;
        }
        None
    }
}

/// Along the arc of curvature `kappa` by `step` from `w`.
fn arc(w: World, kappa: f64, step: f64) -> World {
    let (x, y, phi) = w;
    let dphi = step * kappa;
    let chord = if dphi.abs() < 1e-12 {
        step
    } else {
        2.0 * (dphi / 2.0).sin() / kappa
    };
    (
        x + chord * (phi + dphi / 2.0).cos(),
        y + chord * (phi + dphi / 2.0).sin(),
        phi + dphi,
    )
}

/// `x_b` of the world pose: signed distance to the circle and heading relative to its
/// tangent.
fn state(w: World, r_path: f64) -> [f64; 2] {
    let (x, y, phi) = w;
    [
        x.hypot(y) - r_path,
        proto::geom::wrap_angle(phi - y.atan2(x) - FRAC_PI_2),
    ]
}

/// The largest eigenvalue modulus of a 2 x 2 matrix.
fn spectral_radius(j: [[f64; 2]; 2]) -> f64 {
    let half_tr = (j[0][0] + j[1][1]) / 2.0;
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let disc = half_tr * half_tr - det;
    if disc >= 0.0 {
        half_tr.abs() + disc.sqrt()
    } else {
        det.sqrt()
    }
}

/// Reference point ahead on the circle `|p| = r` at distance `d0` from `(x, y)`: `None`
/// when there is none.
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

/// Iterate the ideal AE map for one `d0` (the robot moves exactly `s` per period, times
/// the tracker's speed fraction).
pub fn trial(alg: Algorithm, r_path: f64, s: f64, d0: f64) -> Trial {
    trial_lag(alg, r_path, s, d0, None)
}

/// Iterate the AE map for one `d0` from the start state; without `lag`, also find the
/// map's fixed point and its [`Trial::rate`]. With `lag`, the robot starts at rest and its
/// speeds follow the references `(s/T, s kappa/T)` (QC: times `1/(1+|A|)`) with the
/// first-order lag of [`crate::analysis::ae_lag`], so the distance per period includes the
/// spin-up and coast-down areas.
pub fn trial_lag(alg: Algorithm, r_path: f64, s: f64, d0: f64, lag: Option<Lag>) -> Trial {
    let Some(map) = Map::new(alg, r_path, s, d0) else {
        return Trial::failed(d0, true);
    };
    let (run, settled) = transient(&map, lag);
    if lag.is_some() {
        return run;
    }
    // The ideal map's fixed point, from the tangent state on the circle (or where the
    // run settled), and its rate; admissible there whatever the run from the start did.
    let local = map
        .fixed_point([0.0, 0.0])
        .or_else(|| settled.and_then(|x| map.fixed_point(x)));
    match local {
        Some((x, rate)) if rate < 1.0 => Trial {
            steady: x[0],
            rate,
            ..run
        },
        _ => Trial {
            rate: f64::INFINITY,
            ..run
        },
    }
}

/// The run of the map from the start state: the trial by the steps to settle (its `rate`
/// infinite) and the state it settled in.
fn transient(map: &Map, lag: Option<Lag>) -> (Trial, Option<[f64; 2]>) {
    let (r_path, s, d0) = (map.r_path, map.s, map.d0);
    let offset = START_FRACTION * s;
    let tol = SETTLE_FRACTION * offset;
    let mut w: World = (r_path + offset, 0.0, FRAC_PI_2);
    let mut speeds = Speeds::default();
    let mut hist = Vec::with_capacity(MAX_STEPS);
    let (mut still, mut prev) = (0, [f64::NAN, f64::NAN]);
    for _ in 0..MAX_STEPS {
        let Some((kappa, step)) = map.command(w) else {
            return (Trial::failed(d0, true), None);
        };
        w = match lag {
            Some(lag) => {
                let v = step / lag.period;
                let mut pose = w;
                speeds = advance(lag, speeds, v, v * kappa, &mut pose);
                pose
            }
            None => arc(w, kappa, step),
        };
        let xb = state(w, r_path);
        if !xb[0].is_finite() || xb[0].abs() > 10.0 * r_path {
            return (Trial::failed(d0, false), None);
        }
        hist.push(xb[0]);
        if (xb[0] - prev[0]).abs() <= STILL * tol && (xb[1] - prev[1]).abs() <= STILL * tol / s {
            still += 1;
        } else {
            still = 0;
        }
        prev = xb;
        if still >= STILL_STEPS {
            break;
        }
    }
    let settled = still >= STILL_STEPS;
    let steady = if settled {
        prev[0]
    } else {
        // Steady state: mean of the last 10 % (a small limit cycle averages out).
        let tail = &hist[hist.len() * 9 / 10..];
        let steady = tail.iter().sum::<f64>() / tail.len() as f64;
        let spread = tail.iter().map(|v| (v - steady).abs()).fold(0.0, f64::max);
        if spread > tol {
            return (Trial::failed(d0, false), None);
        }
        steady
    };
    // The error from the start on; the settling step is the last one outside the band.
    let e: Vec<f64> = std::iter::once(offset)
        .chain(hist.iter().copied())
        .map(|v| (v - steady).abs())
        .collect();
    let steps = hist
        .iter()
        .rposition(|v| (v - steady).abs() > tol)
        .map_or(0, |i| i + 1);
    // Counted fractionally: the band is crossed within the next step where the error,
    // interpolated geometrically between the two steps, reaches it.
    let (out, next) = (e[steps], e.get(steps + 1).copied().unwrap_or(0.0));
    let rank = if out > tol && next > 0.0 {
        steps as f64 + (out / tol).ln() / (out / next).ln()
    } else {
        steps as f64
    };
    let trial = Trial {
        d0,
        steady,
        steps: Some(steps),
        rank,
        rate: f64::INFINITY,
        rejected: false,
    };
    (trial, settled.then_some(prev))
}

/// Candidates per decade of [`candidates`].
pub const PER_DECADE: usize = 100;

/// The candidate look-aheads: 1 mm to 1 m, geometric, [`PER_DECADE`] per decade (steps
/// of 2.3 %).
pub fn candidates() -> Vec<f64> {
    (0..=3 * PER_DECADE)
        .map(|k| 1e-3 * 10f64.powf(k as f64 / PER_DECADE as f64))
        .collect()
}

/// `d0*` for one circle and step (see the module doc), `None` if no candidate qualifies.
pub fn best_d0(alg: Algorithm, r_path: f64, s: f64, eps_e: f64) -> Option<Trial> {
    best_d0_lag(alg, r_path, s, eps_e, None)
}

/// As [`best_d0`], on the map with the speed lag `lag` (`None`: the ideal map, whose
/// grid minimum of [`Trial::rate`] is refined by golden section between its two
/// neighbouring candidates; the refined `d0` replaces it only where it contracts faster).
pub fn best_d0_lag(
    alg: Algorithm,
    r_path: f64,
    s: f64,
    eps_e: f64,
    lag: Option<Lag>,
) -> Option<Trial> {
    let grid = candidates();
    let trials: Vec<Trial> = grid
        .iter()
        .map(|d0| trial_lag(alg, r_path, s, *d0, lag))
        .collect();
    let ok = |t: &&Trial| t.qualifies(eps_e);
    if lag.is_some() {
        return trials.iter().filter(ok).copied().min_by(|a, b| {
            a.rank
                .total_cmp(&b.rank)
                .then(a.steady.abs().total_cmp(&b.steady.abs()))
        });
    }
    let (i, best) = trials
        .iter()
        .enumerate()
        .filter(|(_, t)| t.contracts(eps_e))
        .min_by(|a, b| a.1.rate.total_cmp(&b.1.rate))?;
    let lo = grid[i.saturating_sub(1)];
    let hi = grid[(i + 1).min(grid.len() - 1)];
    let at = |d0: f64| {
        let t = trial(alg, r_path, s, d0);
        t.contracts(eps_e).then_some(t)
    };
    let refined = golden_min(lo, hi, REFINE_STEPS, |d0| {
        at(d0).map_or(f64::INFINITY, |t| t.rate)
    });
    Some(match at(refined) {
        Some(t) if t.rate < best.rate => t,
        _ => *best,
    })
}

/// The minimiser of `f` on `[lo, hi]` by golden-section search (`n` iterations).
fn golden_min(mut lo: f64, mut hi: f64, n: usize, f: impl Fn(f64) -> f64) -> f64 {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..n {
        if fc < fd {
            (hi, d, fd) = (d, c, fc);
            c = hi - g * (hi - lo);
            fc = f(c);
        } else {
            (lo, c, fc) = (c, d, fd);
            d = lo + g * (hi - lo);
            fd = f(d);
        }
    }
    (lo + hi) / 2.0
}

/// One `s_UGV` column of QC's table and its fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QcRow {
    pub d0: Vec<Option<f64>>,
    pub fit: Option<DmaxBeta>,
}

/// QC's `d0*` over `r_path` at step `s` and its fit ([`fit_dmax_beta`]).
pub fn qc_row(r_path: &[f64], s: f64, eps_e: f64, lag: Option<Lag>) -> QcRow {
    let d0: Vec<Option<f64>> = r_path
        .iter()
        .map(|r| best_d0_lag(Algorithm::Qc, *r, s, eps_e, lag).map(|t| t.d0))
        .collect();
    let fit = fit_dmax_beta(s, r_path, &d0);
    QcRow { d0, fit }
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
        assert!(t.steady.abs() < 1e-6, "{t:?}");
        // QC's parabola is not an arc of the circle: it settles off it, but close.
        let q = trial(Algorithm::Qc, 1.2, 0.01, 0.2);
        assert!(q.steps.is_some() && q.steady.abs() < 0.05, "{q:?}");
    }

    #[test]
    fn a_look_ahead_the_robot_passes_in_one_period_is_rejected() {
        // PP moves the whole step: its reference would be behind the next position.
        assert!(trial(Algorithm::Pp, 0.6, 0.05, 0.04).rejected);
        assert!(!trial(Algorithm::Pp, 0.6, 0.05, 0.06).rejected);
        // QC moves s / (1 + |A|): on the small circle a look-ahead below s is admissible.
        let q = trial(Algorithm::Qc, 0.15, 0.05, 0.03);
        assert!(!q.rejected && q.steps.is_some(), "{q:?}");
    }

    #[test]
    fn one_step_of_the_map_is_one_step_of_the_qc_tracker_on_a_circle() {
        // The builtin halfcircle (R 1 m, centre (-1, 0), start at the origin heading +y),
        // the robot 1 cm outside its start, heading along the tangent: the controller's
        // tracker navigating the real path, with Chapter V's law (its first look-ahead is
        // d_max).
        let path = Path::builtin("halfcircle").unwrap();
        let params = QcParams::chapter5();
        let mut real = QuadraticCurve::new(QcParams {
            alpha: 1.0,
            ..params
        });
        let out = real.compute(Pose::new(0.01, 0.0, FRAC_PI_2), &path);
        // The map's decision for the same state relative to its circle, at that look-ahead.
        let d0 = params.d_max;
        let local = Pose::new(1.01, 0.0, FRAC_PI_2);
        let (kappa, frac) = decide(Algorithm::Qc, d0, local, &circle(1.0).unwrap());
        assert!((kappa - out.curvature).abs() < 1e-9, "{kappa} {out:?}");
        assert!((frac - out.cmd.v).abs() < 1e-9, "{frac} {out:?}");
        // And the reference it took is the map's geometric one, at that look-ahead.
        let p = reference(1.0, 1.01, 0.0, d0).unwrap();
        let (dx, dy) = (out.reference[0] + 1.0, out.reference[1]);
        assert!(
            (dx - p[0]).abs() < 1e-9 && (dy - p[1]).abs() < 1e-9,
            "{out:?} {p:?}"
        );
    }

    #[test]
    fn the_rate_is_the_contraction_the_iteration_shows() {
        // Far from its optimum the map converges slowly and monotonically: the error's
        // ratio over late steps is the spectral radius of the Jacobian.
        for (alg, r, s, d0) in [
            (Algorithm::Pp, 1.2, 0.05, 0.3),
            (Algorithm::Qc, 1.2, 0.05, 0.3),
        ] {
            let t = trial(alg, r, s, d0);
            assert!(t.rate > 0.5 && t.rate < 1.0, "{t:?}");
            let map = Map::new(alg, r, s, d0).unwrap();
            let mut xb = [START_FRACTION * s, 0.0];
            let mut e = Vec::new();
            for _ in 0..60 {
                xb = map.step(xb).unwrap();
                e.push((xb[0] - t.steady).abs());
            }
            let ratio = (e[40] / e[20]).powf(1.0 / 20.0);
            assert!((ratio / t.rate - 1.0).abs() < 0.02, "{ratio} {t:?}");
        }
    }

    /// The ideal QC table over Chapter II's grid.
    fn qc_table() -> (Vec<f64>, Vec<QcRow>) {
        let r = vec![0.15, 0.6, 1.2, 1.8];
        let s = [0.01, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30];
        let rows = s.iter().map(|s| qc_row(&r, *s, 0.05, None)).collect();
        (r, rows)
    }

    #[test]
    fn qc_table_has_chapter_two_shape_and_the_fit_of_chapter_five() {
        let (_, rows) = qc_table();
        for (row, s) in rows.iter().zip([0.01, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30]) {
            // A value in every cell.
            let d: Vec<f64> = row.d0.iter().map(|d| d.expect("every QC cell")).collect();
            // Strictly increasing with R_path, two to three and a half times from 0.15 to
            // 1.8 m.
            for w in d.windows(2) {
                assert!(w[1] > w[0], "s {s}: {d:?}");
            }
            let growth = d[3] / d[0];
            assert!((2.0..=3.5).contains(&growth), "s {s}: {d:?}");
        }
        // The grid floor is below the step: at s_UGV = 0.01 m the smallest circle's d0*.
        assert!(rows[0].d0[0].unwrap() < 0.01, "{:?}", rows[0]);
        assert!(candidates()[0] < 0.01 / 5.0);
        // The s_UGV = 0.20 fit within 10 % of Chapter V's d_max 0.2473, beta 0.7509,
        // d_min 0.0771, with the law clamped at the smallest circle as in Chapter V's.
        let f = rows[4].fit.unwrap();
        assert!((f.d_max / 0.2473 - 1.0).abs() < 0.10, "{f:?}");
        assert!((f.beta / 0.7509 - 1.0).abs() < 0.10, "{f:?}");
        assert!((f.d_min / 0.0771 - 1.0).abs() < 0.10, "{f:?}");
        assert!(f.clamped, "{f:?}");
        // beta varies smoothly with the step: from 0.05 m on it falls monotonically.
        let beta: Vec<f64> = rows[1..].iter().map(|r| r.fit.unwrap().beta).collect();
        assert!(beta.windows(2).all(|w| w[1] < w[0]), "{beta:?}");
    }

    #[test]
    fn pp_and_vp_tables_are_flat_in_the_radius() {
        // PP at about 1.21 steps (the linearised map on a line contracts fastest there),
        // VP (k 4) a little shorter.
        for (alg, lo, hi) in [
            (Algorithm::Pp, 1.15, 1.25),
            (Algorithm::Vp { k: 4.0 }, 1.0, 1.15),
        ] {
            for s in [0.01, 0.1, 0.2] {
                let d: Vec<f64> = [0.6, 1.2, 1.8]
                    .iter()
                    .map(|r| best_d0(alg, *r, s, 0.05).unwrap().d0)
                    .collect();
                let (min, max) = d
                    .iter()
                    .fold((f64::MAX, 0.0f64), |a, v| (a.0.min(*v), a.1.max(*v)));
                assert!(max / min < 1.03, "{alg:?} s {s}: {d:?}");
                assert!(
                    d.iter().all(|v| *v > lo * s && *v < hi * s),
                    "{alg:?} s {s}: {d:?}"
                );
            }
        }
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
        assert!(v.steps.is_some() && v.steady.abs() < 1e-6, "{v:?}");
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
}
