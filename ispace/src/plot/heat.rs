//! Heat maps with optional contour lines (marching squares) over a rectangular grid.

use super::{escape, fmt_sig, fmt_tick, Frame};
use std::fmt::Write;

/// Values `z[iy][ix]` over the grid `xs` x `ys` (both increasing). `NaN` cells are grey.
#[derive(Debug, Clone)]
pub struct Grid {
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    pub z: Vec<Vec<f64>>,
}

impl Grid {
    fn range(&self) -> (f64, f64) {
        let mut lo = f64::MAX;
        let mut hi = f64::MIN;
        for v in self.z.iter().flatten().filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        if lo > hi {
            (0.0, 1.0)
        } else if hi - lo < 1e-12 {
            (lo, lo + 1.0)
        } else {
            (lo, hi)
        }
    }
}

/// Viridis-like colour ramp for `t` in [0, 1].
fn color(t: f64) -> String {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let c: Vec<u8> = (0..3)
        .map(|k| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8)
        .collect();
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// Edges of cell `k` of a grid of centres `v` (half-way between neighbours).
fn edges(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    if n == 1 {
        return vec![v[0] - 0.5, v[0] + 0.5];
    }
    let mut e = Vec::with_capacity(n + 1);
    e.push(v[0] - (v[1] - v[0]) / 2.0);
    for k in 0..n - 1 {
        e.push((v[k] + v[k + 1]) / 2.0);
    }
    e.push(v[n - 1] + (v[n - 1] - v[n - 2]) / 2.0);
    e
}

/// Contour segments of level `c` by marching squares over grid centres.
pub fn contour_segments(g: &Grid, c: f64) -> Vec<[[f64; 2]; 2]> {
    let mut segs = Vec::new();
    for iy in 0..g.ys.len().saturating_sub(1) {
        for ix in 0..g.xs.len().saturating_sub(1) {
            let corners = [
                ([g.xs[ix], g.ys[iy]], g.z[iy][ix]),
                ([g.xs[ix + 1], g.ys[iy]], g.z[iy][ix + 1]),
                ([g.xs[ix + 1], g.ys[iy + 1]], g.z[iy + 1][ix + 1]),
                ([g.xs[ix], g.ys[iy + 1]], g.z[iy + 1][ix]),
            ];
            if corners.iter().any(|(_, v)| !v.is_finite()) {
                continue;
            }
            let mut pts = Vec::new();
            for k in 0..4 {
                let (pa, va) = corners[k];
                let (pb, vb) = corners[(k + 1) % 4];
                if (va < c) != (vb < c) {
                    let f = (c - va) / (vb - va);
                    pts.push([pa[0] + f * (pb[0] - pa[0]), pa[1] + f * (pb[1] - pa[1])]);
                }
            }
            if pts.len() == 2 {
                segs.push([pts[0], pts[1]]);
            } else if pts.len() == 4 {
                segs.push([pts[0], pts[1]]);
                segs.push([pts[2], pts[3]]);
            }
        }
    }
    segs
}

/// A heat map of `g` with a colour bar; with `contours > 0`, that many labelled iso-lines.
pub fn heatmap(
    title: &str,
    xlabel: &str,
    ylabel: &str,
    zlabel: &str,
    g: &Grid,
    contours: usize,
) -> String {
    let (w, h) = (620.0, 470.0);
    let (lo, hi) = g.range();
    let (ex, ey) = (edges(&g.xs), edges(&g.ys));
    let f = Frame {
        left: 0.0,
        top: 0.0,
        h,
        ml: 70.0,
        mt: 40.0,
        pw: 440.0,
        ph: 360.0,
        x0: ex[0],
        x1: ex[ex.len() - 1],
        y0: ey[0],
        y1: ey[ey.len() - 1],
    };
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="24" font-size="14">{}</text>"#,
        f.ml,
        escape(title)
    );
    cells(&mut svg, &f, g, (&ex, &ey), (lo, hi));
    iso_lines(&mut svg, &f, g, contours, (lo, hi));
    axes(&mut svg, &f, g, xlabel, ylabel);
    colour_bar(&mut svg, &f, zlabel, (lo, hi));
    svg.push_str("</svg>\n");
    svg
}

/// One rectangle per value, between its cell's edges `ex`, `ey`, coloured over `lo..hi`.
fn cells(svg: &mut String, f: &Frame, g: &Grid, (ex, ey): (&[f64], &[f64]), (lo, hi): (f64, f64)) {
    for (iy, row) in g.z.iter().enumerate() {
        for (ix, v) in row.iter().enumerate() {
            let fill = if v.is_finite() {
                color((v - lo) / (hi - lo))
            } else {
                "#bbbbbb".into()
            };
            let (a, b) = (f.sx(ex[ix]), f.sx(ex[ix + 1]));
            let (c, d) = (f.sy(ey[iy + 1]), f.sy(ey[iy]));
            let _ = writeln!(
                svg,
                r#"<rect x="{a:.2}" y="{c:.2}" width="{:.2}" height="{:.2}" fill="{fill}"><title>{}</title></rect>"#,
                b - a + 0.3,
                d - c + 0.3,
                fmt_tick(*v)
            );
        }
    }
}

/// `contours` iso-lines evenly inside `lo..hi`, each labelled at its middle segment.
fn iso_lines(svg: &mut String, f: &Frame, g: &Grid, contours: usize, (lo, hi): (f64, f64)) {
    for k in 1..=contours {
        let c = lo + (hi - lo) * k as f64 / (contours + 1) as f64;
        let segs = contour_segments(g, c);
        for s in &segs {
            let _ = writeln!(
                svg,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="white" stroke-width="1.2"/>"#,
                f.sx(s[0][0]),
                f.sy(s[0][1]),
                f.sx(s[1][0]),
                f.sy(s[1][1])
            );
        }
        if let Some(s) = segs.get(segs.len() / 2) {
            let _ = writeln!(
                svg,
                r#"<text x="{:.1}" y="{:.1}" fill="white" font-size="10">{}</text>"#,
                f.sx(s[0][0]) + 2.0,
                f.sy(s[0][1]) - 2.0,
                fmt_sig(c)
            );
        }
    }
}

/// The frame, the tick labels (at most about 8 per axis) and the axis labels.
fn axes(svg: &mut String, f: &Frame, g: &Grid, xlabel: &str, ylabel: &str) {
    let (ml, mt, pw, ph) = (f.ml, f.mt, f.pw, f.ph);
    let _ = writeln!(
        svg,
        r##"<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>"##
    );
    let label_every = |n: usize| n.div_ceil(8).max(1);
    let mut last_x = f64::NEG_INFINITY;
    for x in g.xs.iter().step_by(label_every(g.xs.len())) {
        if f.sx(*x) - last_x < 40.0 {
            continue;
        }
        last_x = f.sx(*x);
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            f.sx(*x),
            mt + ph + 14.0,
            fmt_sig(*x)
        );
    }
    for y in g.ys.iter().step_by(label_every(g.ys.len())) {
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
            ml - 4.0,
            f.sy(*y) + 4.0,
            fmt_sig(*y)
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
        ml + pw / 2.0,
        mt + ph + 34.0,
        escape(xlabel)
    );
    let (lx, ly) = (16.0, mt + ph / 2.0);
    let _ = writeln!(
        svg,
        r#"<text x="{lx}" y="{ly}" text-anchor="middle" transform="rotate(-90 {lx} {ly})">{}</text>"#,
        escape(ylabel)
    );
}

/// The colour bar right of the frame, its ends and middle labelled, `zlabel` above it.
fn colour_bar(svg: &mut String, f: &Frame, zlabel: &str, (lo, hi): (f64, f64)) {
    let (mt, ph) = (f.mt, f.ph);
    let bx = f.ml + f.pw + 24.0;
    for k in 0..50 {
        let t = k as f64 / 49.0;
        let _ = writeln!(
            svg,
            r#"<rect x="{bx}" y="{:.1}" width="16" height="{:.1}" fill="{}"/>"#,
            mt + ph * (1.0 - t) - ph / 50.0,
            ph / 50.0 + 0.5,
            color(t)
        );
    }
    for (t, v) in [(0.0, lo), (0.5, (lo + hi) / 2.0), (1.0, hi)] {
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}">{}</text>"#,
            bx + 20.0,
            mt + ph * (1.0 - t) + 4.0,
            fmt_sig(v)
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{bx}" y="{:.1}">{}</text>"#,
        mt - 8.0,
        escape(zlabel)
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contour_of_a_plane_is_a_straight_line_at_the_level() {
        let xs: Vec<f64> = (0..5).map(|i| i as f64).collect();
        let g = Grid {
            xs: xs.clone(),
            ys: xs.clone(),
            z: xs.iter().map(|_| xs.clone()).collect(), // z = x
        };
        let segs = contour_segments(&g, 2.5);
        assert_eq!(segs.len(), 4);
        for s in segs {
            assert!((s[0][0] - 2.5).abs() < 1e-12 && (s[1][0] - 2.5).abs() < 1e-12);
        }
        let svg = heatmap("t", "x", "y", "z", &g, 3);
        assert_eq!(svg.matches("<title>").count(), 25);
        assert!(!svg.contains("NaN"));
    }

    #[test]
    fn colour_ramp_ends() {
        assert_eq!(color(0.0), "#440154");
        assert_eq!(color(1.0), "#fde725");
        assert_eq!(color(2.0), "#fde725");
    }
}
