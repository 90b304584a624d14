//! Arc-length parameterised paths `P(d)` (`docs/PATHS.md`): builtins and file formats.
//!
//! A [`Path`] is a chain of pieces, each a straight line or a circular arc of constant
//! signed curvature, laid end to end from a start pose. Two ways to build one:
//!
//! * [`Path::from_segments`]: a start pose plus [`Segment`]s. Consecutive segments join
//!   with a common tangent, so the path is G1 continuous (position and heading).
//! * [`Path::from_polyline`]: a list of points joined by straight pieces. Position is
//!   continuous, heading jumps at every interior vertex (a corner). `curvature(d)` is 0
//!   everywhere on a polyline (a corner is a point of infinite curvature, which `curvature`
//!   cannot return); [`Path::mean_curvature`] counts each corner's turning angle as an
//!   impulse, i.e. it is `(sum |kappa_i| len_i + sum |corner angles|) / length`.
//!
//! Units: metres, radians (CCW from +x), curvature in 1/m, positive = turning left.
//! Builtins live in [`builtin`](self::builtin) (documented in `docs/PATHS.md`), file
//! parsing in [`parse`](self::parse).
//!
//! Users: `plant_core` (costs, goal), `controller_core` and the trackers (reference
//! point), and the binaries (loading with `common::scenario::load_path`, through `shell::load`).

mod builtin;
mod parse;
mod piece;

#[cfg(test)]
mod tests;

pub use builtin::{builtin_names, halfcircle, HALFCIRCLE_RADIUS, ISPACE_SEGMENTS};

use piece::{Exit, Geometry, Piece};
use proto::geom::{wrap_angle, Pose};

/// Limits that reject absurd paths (from files or code).
pub mod limits {
    /// Maximum number of segments in a segment path.
    pub const MAX_SEGMENTS: usize = 10_000;
    /// Maximum number of polyline points.
    pub const MAX_POINTS: usize = 1_000_000;
    /// Maximum total path length (m).
    pub const MAX_LENGTH: f64 = 100_000.0;
    /// Maximum |coordinate| of the start pose or any point (m).
    pub const MAX_COORD: f64 = 1.0e6;
    /// Maximum |curvature| (1/m): radius at least 1 mm.
    pub const MAX_CURVATURE: f64 = 1000.0;
    /// Maximum turning of a single arc (rad): two full turns.
    pub const MAX_ARC_TURN: f64 = 4.0 * std::f64::consts::PI;
    /// Consecutive polyline points closer than this (m) count as duplicates.
    pub const MIN_EDGE: f64 = 1e-9;
    /// Maximum path file size (bytes).
    pub const MAX_FILE_BYTES: usize = 64 * 1024 * 1024;
}

/// Errors building or parsing a path.
#[derive(Debug, thiserror::Error)]
pub enum PathError {
    #[error("unknown builtin path `{0}` (known: ispace, turn90, halfcircle)")]
    UnknownBuiltin(String),
    #[error("path file: {0}")]
    Parse(String),
    #[error("path is invalid: {0}")]
    Invalid(String),
}

/// One segment: a straight line or a circular arc.
#[derive(Debug, Clone, PartialEq)]
pub enum Segment {
    Line {
        length: f64,
    },
    /// Signed curvature (1/m, positive = left turn) and arc length.
    Arc {
        curvature: f64,
        length: f64,
    },
}

impl Segment {
    /// Arc length of the segment (m).
    pub fn length(&self) -> f64 {
        match *self {
            Segment::Line { length } | Segment::Arc { length, .. } => length,
        }
    }

    /// Signed curvature (1/m); 0 for a line.
    pub fn curvature(&self) -> f64 {
        match *self {
            Segment::Line { .. } => 0.0,
            Segment::Arc { curvature, .. } => curvature,
        }
    }
}

/// Closest point on a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Arc length of the closest point.
    pub d: f64,
    /// Distance from the query point to it.
    pub distance: f64,
}

/// A continuous path made of segments (or a polyline), parameterised by arc length.
#[derive(Debug, Clone)]
pub struct Path {
    name: String,
    start: Pose,
    /// The segments as given (for a polyline: one `Line` per edge).
    segments: Vec<Segment>,
    /// Placed pieces, one per segment, with cumulative arc length `d0`.
    pieces: Vec<Piece>,
    /// Query-independent closest-point data of each piece (same order as `pieces`).
    geometry: Vec<Geometry>,
    length: f64,
    /// Sum of |heading jumps| at polyline corners (rad); 0 for segment paths.
    corner_turning: f64,
    polyline: bool,
}

impl Path {
    /// Builtin paths by name: `ispace`, `turn90`, `halfcircle`.
    pub fn builtin(name: &str) -> Result<Path, PathError> {
        builtin::by_name(name)
    }

    /// Parse a path file's text. Formats documented in `docs/PATHS.md`.
    pub fn parse(name: &str, text: &str) -> Result<Path, PathError> {
        parse::parse(name, text)
    }

    /// A straight line of `length` m from the origin along +x (named `line`).
    pub fn straight(length: f64) -> Result<Path, PathError> {
        Path::from_segments(
            "line",
            Pose::new(0.0, 0.0, 0.0),
            vec![Segment::Line { length }],
        )
    }

    /// Build a G1 path from a start pose and segments (lengths > 0, finite; see [`limits`]).
    pub fn from_segments(
        name: &str,
        start: Pose,
        segments: Vec<Segment>,
    ) -> Result<Path, PathError> {
        use limits::*;
        check_start(start)?;
        if segments.is_empty() {
            return Err(PathError::Invalid("no segments".into()));
        }
        if segments.len() > MAX_SEGMENTS {
            return Err(PathError::Invalid(format!(
                "{} segments (at most {MAX_SEGMENTS})",
                segments.len()
            )));
        }
        let mut pieces = Vec::with_capacity(segments.len());
        let (mut x, mut y, mut phi, mut d) = (start.x, start.y, start.phi, 0.0);
        for (i, seg) in segments.iter().enumerate() {
            let n = i + 1;
            let (len, kappa) = (seg.length(), seg.curvature());
            if !len.is_finite() || len <= 0.0 {
                return Err(PathError::Invalid(format!(
                    "segment {n}: length must be finite and > 0 (got {len})"
                )));
            }
            if !kappa.is_finite() || kappa.abs() > MAX_CURVATURE {
                return Err(PathError::Invalid(format!(
                    "segment {n}: curvature must be finite with |curvature| <= {MAX_CURVATURE} 1/m (got {kappa})"
                )));
            }
            if (kappa * len).abs() > MAX_ARC_TURN {
                return Err(PathError::Invalid(format!(
                    "segment {n}: arc turns {:.1} deg (at most 720 deg)",
                    (kappa * len).abs().to_degrees()
                )));
            }
            if d + len > MAX_LENGTH {
                return Err(PathError::Invalid(format!(
                    "total length exceeds {MAX_LENGTH} m at segment {n}"
                )));
            }
            let p = Piece {
                d0: d,
                len,
                x0: x,
                y0: y,
                phi0: phi,
                kappa,
            };
            [x, y] = p.point(len);
            phi = wrap_angle(p.end_heading());
            d += len;
            if x.abs() > MAX_COORD || y.abs() > MAX_COORD {
                return Err(PathError::Invalid(format!(
                    "segment {n} ends outside +-{MAX_COORD} m"
                )));
            }
            pieces.push(p);
        }
        let geometry = pieces.iter().map(Piece::geometry).collect();
        Ok(Path {
            name: name.to_string(),
            geometry,
            start: Pose::new(start.x, start.y, wrap_angle(start.phi)),
            segments,
            pieces,
            length: d,
            corner_turning: 0.0,
            polyline: false,
        })
    }

    /// Build a polyline path through `points` (at least 2, no two consecutive equal). The
    /// start pose is the first point, heading along the first edge.
    pub fn from_polyline(name: &str, points: &[[f64; 2]]) -> Result<Path, PathError> {
        use limits::*;
        if points.len() < 2 {
            return Err(PathError::Invalid(format!(
                "a polyline needs at least 2 points (got {})",
                points.len()
            )));
        }
        if points.len() > MAX_POINTS {
            return Err(PathError::Invalid(format!(
                "{} points (at most {MAX_POINTS})",
                points.len()
            )));
        }
        for (i, p) in points.iter().enumerate() {
            if !p[0].is_finite()
                || !p[1].is_finite()
                || p[0].abs() > MAX_COORD
                || p[1].abs() > MAX_COORD
            {
                return Err(PathError::Invalid(format!(
                    "point {}: coordinates must be finite and within +-{MAX_COORD} m",
                    i + 1
                )));
            }
        }
        let mut pieces = Vec::with_capacity(points.len() - 1);
        let mut segments = Vec::with_capacity(points.len() - 1);
        let (mut d, mut turning) = (0.0, 0.0);
        let mut prev_phi: Option<f64> = None;
        for (i, w) in points.windows(2).enumerate() {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let len = dx.hypot(dy);
            if len < MIN_EDGE {
                return Err(PathError::Invalid(format!(
                    "points {} and {} coincide (duplicate consecutive points)",
                    i + 1,
                    i + 2
                )));
            }
            let phi = dy.atan2(dx);
            if let Some(pp) = prev_phi {
                turning += wrap_angle(phi - pp).abs();
            }
            prev_phi = Some(phi);
            pieces.push(Piece {
                d0: d,
                len,
                x0: w[0][0],
                y0: w[0][1],
                phi0: phi,
                kappa: 0.0,
            });
            segments.push(Segment::Line { length: len });
            d += len;
        }
        if d > MAX_LENGTH {
            return Err(PathError::Invalid(format!(
                "total length {d:.1} m exceeds {MAX_LENGTH} m"
            )));
        }
        let start = Pose::new(points[0][0], points[0][1], pieces[0].phi0);
        let geometry = pieces.iter().map(Piece::geometry).collect();
        Ok(Path {
            name: name.to_string(),
            geometry,
            start,
            segments,
            pieces,
            length: d,
            corner_turning: turning,
            polyline: true,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The segments (for a polyline: one `Line` per edge; the corners are not segments).
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// True when built from a polyline (heading jumps at the vertices).
    pub fn is_polyline(&self) -> bool {
        self.polyline
    }

    /// Total arc length (m).
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Index of the piece holding arc length `d` (already clamped). At a boundary the
    /// later piece is chosen.
    fn piece_index(&self, d: f64) -> usize {
        self.pieces.partition_point(|p| p.d0 <= d).saturating_sub(1)
    }

    fn clamp_d(&self, d: f64) -> f64 {
        if d.is_nan() {
            0.0
        } else {
            d.clamp(0.0, self.length)
        }
    }

    /// The piece at `d` and the local arc length within it.
    fn locate(&self, d: f64) -> (&Piece, f64) {
        let d = self.clamp_d(d);
        let p = &self.pieces[self.piece_index(d)];
        (p, (d - p.d0).clamp(0.0, p.len))
    }

    /// Point at arc length `d` (clamped to [0, length]).
    pub fn point(&self, d: f64) -> [f64; 2] {
        let (p, s) = self.locate(d);
        p.point(s)
    }

    /// Tangent heading at `d` (rad), wrapped to (-pi, pi].
    pub fn heading(&self, d: f64) -> f64 {
        let (p, s) = self.locate(d);
        wrap_angle(p.heading(s))
    }

    /// Signed curvature at `d` (1/m). 0 on a polyline (see the module doc).
    pub fn curvature(&self, d: f64) -> f64 {
        self.locate(d).0.kappa
    }

    /// Pose at the start of the path (where the robot starts).
    pub fn start_pose(&self) -> Pose {
        self.start
    }

    /// End point.
    pub fn end(&self) -> [f64; 2] {
        self.point(self.length())
    }

    /// Tangent heading at the end of the path (rad).
    pub fn end_heading(&self) -> f64 {
        self.heading(self.length)
    }

    /// Arc lengths of the boundaries between segments (excluding 0 and the length).
    pub fn segment_boundaries(&self) -> Vec<f64> {
        self.pieces.iter().skip(1).map(|p| p.d0).collect()
    }

    /// Length-weighted mean of |curvature| (1/m): total absolute turning / length. For a
    /// polyline the corner angles count as the turning (see the module doc).
    pub fn mean_curvature(&self) -> f64 {
        let arcs: f64 = self.pieces.iter().map(|p| (p.kappa * p.len).abs()).sum();
        (arcs + self.corner_turning) / self.length
    }

    /// Closest point on the whole path to `(x, y)`; `D` of the J1 cost is its distance.
    /// Exact (closed form per piece, O(number of pieces)); ties go to the smaller `d`.
    /// A non-finite query gives `distance = inf` at `d = 0`.
    pub fn nearest(&self, x: f64, y: f64) -> Nearest {
        let mut best = Nearest {
            d: 0.0,
            distance: f64::INFINITY,
        };
        if !x.is_finite() || !y.is_finite() {
            return best;
        }
        for (p, g) in self.pieces.iter().zip(&self.geometry) {
            let (s, dist) = p.nearest_in(g, [x, y]);
            if dist < best.distance {
                best = Nearest {
                    d: p.d0 + s,
                    distance: dist,
                };
            }
        }
        best
    }

    /// [`nearest`](Self::nearest) searched from a hint: `hint_d` is an arc length near the
    /// answer (e.g. the previous sample's). The result is always exactly that of
    /// [`nearest`](Self::nearest); the hint only makes it cheaper. The pieces around the
    /// hint (its piece and both neighbours) are solved first; every other piece is solved
    /// only when the disc containing it comes closer than the best distance so far (one
    /// `hypot` each otherwise). A bad hint costs at most the full search.
    pub fn nearest_from(&self, x: f64, y: f64, hint_d: f64) -> Nearest {
        if !x.is_finite() || !y.is_finite() || self.pieces.len() <= 3 {
            return self.nearest(x, y);
        }
        let n = self.pieces.len();
        let h = if hint_d.is_finite() {
            self.piece_index(self.clamp_d(hint_d))
        } else {
            0
        };
        let (lo, hi) = (h.saturating_sub(1), (h + 1).min(n - 1));
        // (distance, piece index, d): the full search keeps the first piece of least
        // distance, i.e. the least (distance, index).
        let mut best = (f64::INFINITY, usize::MAX, 0.0);
        let consider = |i: usize, best: &mut (f64, usize, f64)| {
            let (p, g) = (&self.pieces[i], &self.geometry[i]);
            let (s, dist) = p.nearest_in(g, [x, y]);
            if dist < best.0 || (dist == best.0 && i < best.1) {
                *best = (dist, i, p.d0 + s);
            }
        };
        for i in lo..=hi {
            consider(i, &mut best);
        }
        for i in (0..lo).chain(hi + 1..n) {
            let [cx, cy, r] = self.geometry[i].bound;
            // Strictly farther than the best (with a margin for rounding): cannot win.
            if (x - cx).hypot(y - cy) - r > best.0 * (1.0 + 1e-12) + 1e-12 {
                continue;
            }
            consider(i, &mut best);
        }
        if best.1 == usize::MAX {
            return self.nearest(x, y);
        }
        Nearest {
            d: best.2,
            distance: best.0,
        }
    }

    /// The first arc length `d >= from_d` where the path leaves the circle of `radius`
    /// around `(x, y)` (the trackers' look-ahead reference point, `docs/TRACKERS.md`), or
    /// the path's length when the path stays inside up to its end. `None` when `P(from_d)`
    /// is itself outside the circle (robot off the path or behind the previous reference)
    /// or the input is not finite.
    pub fn circle_exit(&self, from_d: f64, x: f64, y: f64, radius: f64) -> Option<f64> {
        if !x.is_finite() || !y.is_finite() || !radius.is_finite() || radius <= 0.0 {
            return None;
        }
        let from_d = self.clamp_d(from_d);
        let q = [x, y];
        let p = self.point(from_d);
        if (p[0] - x).hypot(p[1] - y) > radius * (1.0 + 1e-12) + 1e-12 {
            return None;
        }
        let first = self.piece_index(from_d);
        for (i, piece) in self.pieces.iter().enumerate().skip(first) {
            let s_lo = if i == first {
                (from_d - piece.d0).clamp(0.0, piece.len)
            } else {
                // The previous piece ended inside; if rounding says this start is already
                // outside, the exit is the boundary itself.
                if (piece.x0 - x).hypot(piece.y0 - y) > radius {
                    return Some(piece.d0.clamp(from_d, self.length));
                }
                0.0
            };
            if let Exit::At(s) = piece.circle_exit(q, radius, s_lo) {
                return Some((piece.d0 + s).clamp(from_d, self.length));
            }
        }
        Some(self.length)
    }

    /// True when `(x, y)` has arrived at the destination: within `radius` of the end point,
    /// or past the finish line (the normal to the path at its end) within `radius` of it.
    ///
    /// Precisely, with `e` the end point and `t`, `n` the unit tangent and normal there:
    /// `|q - e| <= radius`, or `(q - e).t >= 0` and `|(q - e).n| <= radius`.
    pub fn at_goal(&self, x: f64, y: f64, radius: f64) -> bool {
        if !x.is_finite() || !y.is_finite() || radius.is_nan() || radius < 0.0 {
            return false;
        }
        let e = self.end();
        let (dx, dy) = (x - e[0], y - e[1]);
        if dx.hypot(dy) <= radius {
            return true;
        }
        let h = self.end_heading();
        let along = dx * h.cos() + dy * h.sin();
        let across = -dx * h.sin() + dy * h.cos();
        along >= 0.0 && across.abs() <= radius
    }
}

fn check_start(start: Pose) -> Result<(), PathError> {
    if !start.is_finite() || start.x.abs() > limits::MAX_COORD || start.y.abs() > limits::MAX_COORD
    {
        return Err(PathError::Invalid(format!(
            "start pose must be finite and within +-{} m (got x={}, y={}, phi={})",
            limits::MAX_COORD,
            start.x,
            start.y,
            start.phi
        )));
    }
    Ok(())
}
