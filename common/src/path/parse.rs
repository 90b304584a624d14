//! Path file parsing (formats in `docs/PATHS.md`): a TOML segment file or a CSV polyline.
//!
//! The format is sniffed from the first line that is neither blank nor a `#` comment: a
//! line starting with `[` or containing `=` means TOML, anything else CSV. Every error is
//! a one-line [`PathError::Parse`] naming the line and/or field.

use super::{limits, Path, PathError, Segment};
use proto::geom::Pose;
use serde::Deserialize;
use toml::Spanned;

/// Parse a path file's text (TOML segments or CSV polyline).
pub(super) fn parse(name: &str, text: &str) -> Result<Path, PathError> {
    if text.len() > limits::MAX_FILE_BYTES {
        return Err(PathError::Parse(format!(
            "file is {} bytes (at most {})",
            text.len(),
            limits::MAX_FILE_BYTES
        )));
    }
    let first = text
        .lines()
        .map(strip_comment)
        .find(|l| !l.is_empty())
        .ok_or_else(|| PathError::Parse("empty file: no segments or points".into()))?;
    if first.starts_with('[') || first.contains('=') {
        parse_toml(name, text)
    } else {
        parse_csv(name, text)
    }
}

fn strip_comment(line: &str) -> &str {
    line.split('#').next().unwrap_or("").trim()
}

/// 1-based line number of byte offset `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    let at = at.min(text.len());
    text.as_bytes()[..at]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    start: Spanned<RawStart>,
    #[serde(default)]
    segment: Vec<Spanned<RawSegment>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStart {
    x: f64,
    y: f64,
    phi: Option<f64>,
    phi_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegment {
    kind: String,
    length: Option<f64>,
    curvature: Option<f64>,
    radius: Option<f64>,
    angle_deg: Option<f64>,
}

fn parse_toml(name: &str, text: &str) -> Result<Path, PathError> {
    let raw: RawFile = toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| line_of(text, s.start));
        let msg = e.message().trim().replace('\n', "; ");
        match line {
            Some(l) => PathError::Parse(format!("line {l}: {msg}")),
            None => PathError::Parse(msg),
        }
    })?;
    let start_line = line_of(text, raw.start.span().start);
    let s = raw.start.get_ref();
    let phi = match (s.phi, s.phi_deg) {
        (Some(p), None) => p,
        (None, Some(deg)) => deg.to_radians(),
        (None, None) => {
            return Err(PathError::Parse(format!(
                "line {start_line}: `start` needs `phi` (rad) or `phi_deg`"
            )))
        }
        (Some(_), Some(_)) => {
            return Err(PathError::Parse(format!(
                "line {start_line}: `start` has both `phi` and `phi_deg`; give one"
            )))
        }
    };
    for (field, v) in [("x", s.x), ("y", s.y), ("phi", phi)] {
        if !v.is_finite() || v.abs() > limits::MAX_COORD {
            return Err(PathError::Parse(format!(
                "line {start_line}: `start.{field}` must be finite and within +-{} (got {v})",
                limits::MAX_COORD
            )));
        }
    }
    if raw.segment.is_empty() {
        return Err(PathError::Parse(
            "no segments: add at least one `[[segment]]` table".into(),
        ));
    }
    if raw.segment.len() > limits::MAX_SEGMENTS {
        return Err(PathError::Parse(format!(
            "{} segments (at most {})",
            raw.segment.len(),
            limits::MAX_SEGMENTS
        )));
    }
    let mut segments = Vec::with_capacity(raw.segment.len());
    for (i, spanned) in raw.segment.iter().enumerate() {
        let line = line_of(text, spanned.span().start);
        let seg = convert_segment(spanned.get_ref())
            .map_err(|m| PathError::Parse(format!("segment {} (line {line}): {m}", i + 1)))?;
        segments.push(seg);
    }
    Path::from_segments(name, Pose::new(s.x, s.y, phi), segments).map_err(|e| match e {
        PathError::Invalid(m) => PathError::Parse(m),
        other => other,
    })
}

fn finite_positive(field: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("`{field}` must be finite and > 0 (got {v})"))
    }
}

fn convert_segment(r: &RawSegment) -> Result<Segment, String> {
    match r.kind.as_str() {
        "line" => {
            if r.curvature.is_some() || r.radius.is_some() || r.angle_deg.is_some() {
                return Err("a line takes only `length`".into());
            }
            let length = r.length.ok_or("line needs `length`")?;
            Ok(Segment::Line {
                length: finite_positive("length", length)?,
            })
        }
        "arc" => match (r.curvature, r.length, r.radius, r.angle_deg) {
            (Some(k), Some(len), None, None) => {
                if !k.is_finite() || k == 0.0 {
                    return Err(format!(
                        "`curvature` must be finite and non-zero (got {k}); use kind = \"line\" for straight"
                    ));
                }
                Ok(Segment::Arc {
                    curvature: k,
                    length: finite_positive("length", len)?,
                })
            }
            (None, None, Some(rad), Some(deg)) => {
                let rad = finite_positive("radius", rad)?;
                if !deg.is_finite() || deg == 0.0 {
                    return Err(format!(
                        "`angle_deg` must be finite and non-zero (got {deg})"
                    ));
                }
                let turn = deg.to_radians();
                Ok(Segment::Arc {
                    curvature: turn.signum() / rad,
                    length: rad * turn.abs(),
                })
            }
            _ => Err(
                "an arc takes either `curvature` and `length`, or `radius` and `angle_deg`".into(),
            ),
        },
        _ => Err("unknown `kind` (expected \"line\" or \"arc\")".to_string()),
    }
}

fn parse_number(field: &str, s: &str, line: usize) -> Result<f64, PathError> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| PathError::Parse(format!("line {line}: {field} is not a number")))?;
    if !v.is_finite() {
        return Err(PathError::Parse(format!(
            "line {line}: {field} is not finite"
        )));
    }
    Ok(v)
}

fn parse_csv(name: &str, text: &str) -> Result<Path, PathError> {
    let mut points: Vec<[f64; 2]> = Vec::new();
    let mut seen_data = false;
    for (i, raw_line) in text.lines().enumerate() {
        let n = i + 1;
        let line = strip_comment(raw_line);
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != 2 {
            return Err(PathError::Parse(format!(
                "line {n}: expected `x,y`, got {} field(s)",
                fields.len()
            )));
        }
        // One optional header line before the first point, e.g. `x,y`.
        if !seen_data && fields.iter().all(|f| f.trim().parse::<f64>().is_err()) {
            seen_data = true;
            continue;
        }
        seen_data = true;
        if points.len() >= limits::MAX_POINTS {
            return Err(PathError::Parse(format!(
                "line {n}: more than {} points",
                limits::MAX_POINTS
            )));
        }
        let x = parse_number("x", fields[0], n)?;
        let y = parse_number("y", fields[1], n)?;
        if x.abs() > limits::MAX_COORD || y.abs() > limits::MAX_COORD {
            return Err(PathError::Parse(format!(
                "line {n}: coordinates must be within +-{} m",
                limits::MAX_COORD
            )));
        }
        if let Some(prev) = points.last() {
            if (x - prev[0]).hypot(y - prev[1]) < limits::MIN_EDGE {
                return Err(PathError::Parse(format!(
                    "line {n}: point ({x}, {y}) duplicates the previous point"
                )));
            }
        }
        points.push([x, y]);
    }
    if points.len() < 2 {
        return Err(PathError::Parse(format!(
            "a polyline needs at least 2 points (got {})",
            points.len()
        )));
    }
    Path::from_polyline(name, &points).map_err(|e| match e {
        PathError::Invalid(m) => PathError::Parse(m),
        other => other,
    })
}
