//! Builtin paths: `ispace` (the Chapter V five-segment path, designed here to the
//! properties Chapter V states), `turn90` (Chapter IV) and `halfcircle` (Chapter III).
//! Tables in `docs/PATHS.md`.

use super::{Path, PathError, Segment};
use proto::geom::Pose;
use std::f64::consts::{FRAC_PI_2, PI};

/// Names accepted by [`Path::builtin`].
pub fn builtin_names() -> &'static [&'static str] {
    &["ispace", "turn90", "halfcircle"]
}

/// Radius of the builtin `halfcircle` (m).
pub const HALFCIRCLE_RADIUS: f64 = 1.0;

/// The `ispace` path (the dissertation did not publish its path; this one is designed to
/// its stated properties). Start pose `(0, 0)`, heading `0` (+x).
///
/// | # | kind | curvature (1/m) | radius (m) | turn (deg) | length (m) |
/// |---|------|-----------------|------------|------------|------------|
/// | 1 | line |  0              | -          |    0       | 0.600      |
/// | 2 | arc  | +1.5 (left)     | 0.6667     |  +90       | pi/3 = 1.0472 |
/// | 3 | arc  | -2.5 (right)    | 0.4        | -180       | 0.4 pi = 1.2566 |
/// | 4 | arc  | +4.0 (left)     | 0.25       | +180       | pi/4 = 0.7854 |
/// | 5 | line |  0              | -          |    0       | 0.540      |
///
/// Total length 4.2292 m; total absolute turning 450 deg = 7.8540 rad; length-weighted mean
/// |curvature| = 7.8540 / 4.2292 = 1.8571 1/m (Chapter V: 1.8573). Tightest radius
/// 0.25 m at #4. End point (2.5667, 1.2067), end heading +90 deg.
pub const ISPACE_SEGMENTS: [Segment; 5] = [
    Segment::Line { length: 0.6 },
    Segment::Arc {
        curvature: 1.5,
        length: FRAC_PI_2 / 1.5,
    },
    Segment::Arc {
        curvature: -2.5,
        length: PI / 2.5,
    },
    Segment::Arc {
        curvature: 4.0,
        length: PI / 4.0,
    },
    Segment::Line { length: 0.54 },
];

/// Look up a builtin by name.
pub(super) fn by_name(name: &str) -> Result<Path, PathError> {
    match name {
        "ispace" => {
            Path::from_segments("ispace", Pose::new(0.0, 0.0, 0.0), ISPACE_SEGMENTS.to_vec())
        }
        "turn90" => turn90(),
        "halfcircle" => halfcircle(HALFCIRCLE_RADIUS),
        other => Err(PathError::UnknownBuiltin(other.to_string())),
    }
}

/// Chapter IV: `x = 0, y = d` for `d <= 0.5`; `x = d - 0.5, y = 0.5` for `0.5 < d <= 1.5`.
/// A polyline (0,0) -> (0,0.5) -> (1,0.5): start heading +y, sharp 90-degree right corner.
fn turn90() -> Result<Path, PathError> {
    Path::from_polyline("turn90", &[[0.0, 0.0], [0.0, 0.5], [1.0, 0.5]])
}

/// Chapter III: `x = R (cos(d/R) - 1)`, `y = R sin(d/R)`, `d in [0, pi R]`: start at the
/// origin heading +y, turning left (centre at `(-R, 0)`), ending at `(-2R, 0)` heading -y.
pub fn halfcircle(radius: f64) -> Result<Path, PathError> {
    if !radius.is_finite() || radius <= 0.0 {
        return Err(PathError::Invalid(format!(
            "half-circle radius must be finite and > 0 (got {radius})"
        )));
    }
    Path::from_segments(
        "halfcircle",
        Pose::new(0.0, 0.0, FRAC_PI_2),
        vec![Segment::Arc {
            curvature: 1.0 / radius,
            length: PI * radius,
        }],
    )
}
