//! Line panels (x-y series, vertical markers, optional equal aspect) laid out in a grid.

use super::{escape, fmt_tick, ticks, Frame};
use std::fmt::Write;

/// One polyline (or, with `dots`, a scatter) in a panel.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub color: String,
    pub width: f64,
    pub dots: bool,
    pub points: Vec<[f64; 2]>,
}

impl Series {
    pub fn new(label: &str, color: &str, points: Vec<[f64; 2]>) -> Self {
        Self {
            label: label.into(),
            color: color.into(),
            width: 1.5,
            dots: false,
            points,
        }
    }
    pub fn width(mut self, w: f64) -> Self {
        self.width = w;
        self
    }
    pub fn dots(mut self) -> Self {
        self.dots = true;
        self
    }
}

/// One panel: axes, series, vertical marker lines (e.g. segment boundaries) and points
/// marked with circles.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub xlabel: String,
    pub ylabel: String,
    pub series: Vec<Series>,
    pub vlines: Vec<f64>,
    pub markers: Vec<[f64; 2]>,
    pub equal_aspect: bool,
    /// Force y to start at 0 (costs, speeds).
    pub y_from_zero: bool,
}

impl Panel {
    pub fn new(title: &str, xlabel: &str, ylabel: &str) -> Self {
        Self {
            title: title.into(),
            xlabel: xlabel.into(),
            ylabel: ylabel.into(),
            ..Default::default()
        }
    }

    fn bounds(&self) -> (f64, f64, f64, f64) {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .chain(self.markers.iter())
            .filter(|p| p[0].is_finite() && p[1].is_finite())
        {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
        if x0 > x1 {
            return (0.0, 1.0, 0.0, 1.0);
        }
        if self.y_from_zero {
            y0 = y0.min(0.0);
        }
        if x1 - x0 < 1e-12 {
            x1 = x0 + 1.0;
        }
        if y1 - y0 < 1e-12 {
            y1 = y0 + 1.0;
        }
        let py = 0.05 * (y1 - y0);
        let y0 = if self.y_from_zero && y0 >= 0.0 {
            0.0
        } else {
            y0 - py
        };
        (x0, x1, y0, y1 + py)
    }

    /// Render into the rectangle `(left, top, width, height)` of an SVG.
    pub fn render(&self, svg: &mut String, left: f64, top: f64, w: f64, h: f64) {
        let f = self.frame(left, top, w, h);
        self.axes(svg, &f);
        for &v in &self.vlines {
            if v >= f.x0 && v <= f.x1 {
                let _ = writeln!(
                    svg,
                    r##"<line x1="{0:.1}" y1="{1:.1}" x2="{0:.1}" y2="{2:.1}" stroke="#d22" stroke-dasharray="4 3"/>"##,
                    f.sx(v),
                    top + f.mt,
                    top + f.mt + f.ph
                );
            }
        }
        for s in &self.series {
            series(svg, &f, s);
        }
        for m in &self.markers {
            let _ = writeln!(
                svg,
                r##"<circle cx="{:.1}" cy="{:.1}" r="4.5" fill="none" stroke="#d22" stroke-width="2"/>"##,
                f.sx(m[0]),
                f.sy(m[1])
            );
        }
        self.legend(svg, &f);
    }

    /// The plot area inside `(left, top, w, h)` and the data range it shows (widened on
    /// one axis for equal aspect).
    fn frame(&self, left: f64, top: f64, w: f64, h: f64) -> Frame {
        let (ml, mr, mt, mb) = (62.0, 14.0, 26.0, 44.0);
        let (pw, ph) = (w - ml - mr, h - mt - mb);
        let (mut x0, mut x1, mut y0, mut y1) = self.bounds();
        if self.equal_aspect {
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            let s = ((x1 - x0) / pw).max((y1 - y0) / ph) * 1.05;
            x0 = cx - s * pw / 2.0;
            x1 = cx + s * pw / 2.0;
            y0 = cy - s * ph / 2.0;
            y1 = cy + s * ph / 2.0;
        }
        Frame {
            left,
            top,
            h,
            ml,
            mt,
            pw,
            ph,
            x0,
            x1,
            y0,
            y1,
        }
    }

    /// Title, frame, grid lines with their tick labels, axis labels.
    fn axes(&self, svg: &mut String, f: &Frame) {
        let (left, top, ml, mt, pw, ph) = (f.left, f.top, f.ml, f.mt, f.pw, f.ph);
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" font-size="13" font-weight="bold">{}</text>"#,
            left + ml,
            top + 17.0,
            escape(&self.title)
        );
        let _ = writeln!(
            svg,
            r##"<rect x="{:.1}" y="{:.1}" width="{pw:.1}" height="{ph:.1}" fill="none" stroke="#444"/>"##,
            left + ml,
            top + mt
        );
        for t in ticks(f.x0, f.x1, 6) {
            let _ = writeln!(
                svg,
                r##"<line x1="{0:.1}" y1="{1:.1}" x2="{0:.1}" y2="{2:.1}" stroke="#e4e4e4"/><text x="{0:.1}" y="{3:.1}" text-anchor="middle">{4}</text>"##,
                f.sx(t),
                top + mt,
                top + mt + ph,
                top + mt + ph + 14.0,
                fmt_tick(t)
            );
        }
        for t in ticks(f.y0, f.y1, 5) {
            let _ = writeln!(
                svg,
                r##"<line x1="{1:.1}" y1="{0:.1}" x2="{2:.1}" y2="{0:.1}" stroke="#e4e4e4"/><text x="{3:.1}" y="{4:.1}" text-anchor="end">{5}</text>"##,
                f.sy(t),
                left + ml,
                left + ml + pw,
                left + ml - 4.0,
                f.sy(t) + 4.0,
                fmt_tick(t)
            );
        }
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            left + ml + pw / 2.0,
            top + f.h - 12.0,
            escape(&self.xlabel)
        );
        let (lx, ly) = (left + 14.0, top + mt + ph / 2.0);
        let _ = writeln!(
            svg,
            r#"<text x="{lx:.1}" y="{ly:.1}" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"#,
            escape(&self.ylabel)
        );
    }

    /// One entry per labelled series, left to right along the top of the frame.
    fn legend(&self, svg: &mut String, f: &Frame) {
        let mut lx = f.left + f.ml + 6.0;
        let ly = f.top + f.mt + 14.0;
        for s in self.series.iter().filter(|s| !s.label.is_empty()) {
            let _ = writeln!(
                svg,
                r#"<line x1="{lx:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="3"/><text x="{:.1}" y="{ly:.1}">{}</text>"#,
                ly - 4.0,
                lx + 16.0,
                ly - 4.0,
                s.color,
                lx + 20.0,
                escape(&s.label)
            );
            lx += 30.0 + 7.0 * s.label.len() as f64;
        }
    }
}

/// A series: dots, or a polyline of at most about 2000 vertices.
fn series(svg: &mut String, f: &Frame, s: &Series) {
    let pts: Vec<&[f64; 2]> = s
        .points
        .iter()
        .filter(|p| p[0].is_finite() && p[1].is_finite())
        .collect();
    // Pixels with one decimal, as `{:.1}` writes them (`push_fixed`: thousands of points).
    let px = |out: &mut String, v: f64| common::decimal::push_fixed(out, v, 1);
    if s.dots {
        for p in pts {
            svg.push_str(r#"<circle cx=""#);
            px(svg, f.sx(p[0]));
            svg.push_str(r#"" cy=""#);
            px(svg, f.sy(p[1]));
            let _ = writeln!(svg, r#"" r="2.5" fill="{}"/>"#, s.color);
        }
        return;
    }
    let mut d = String::new();
    let stride = (pts.len() / 2000).max(1);
    for (i, p) in pts.iter().enumerate() {
        if i % stride == 0 || i + 1 == pts.len() {
            px(&mut d, f.sx(p[0]));
            d.push(',');
            px(&mut d, f.sy(p[1]));
            d.push(' ');
        }
    }
    let _ = writeln!(
        svg,
        r#"<polyline points="{d}" fill="none" stroke="{}" stroke-width="{}" stroke-linejoin="round"/>"#,
        s.color, s.width
    );
}

/// Panels in a grid of `cols` columns, with a title.
#[derive(Debug, Clone)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<Panel>,
    pub cols: usize,
    pub panel_w: f64,
    pub panel_h: f64,
}

impl Figure {
    pub fn new(title: &str, panels: Vec<Panel>, cols: usize) -> Self {
        Self {
            title: title.into(),
            panels,
            cols: cols.max(1),
            panel_w: 520.0,
            panel_h: 380.0,
        }
    }

    pub fn to_svg(&self) -> String {
        let rows = self.panels.len().div_ceil(self.cols);
        let (w, h) = (
            self.panel_w * self.cols as f64,
            36.0 + self.panel_h * rows as f64,
        );
        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="11">"#
        );
        let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            svg,
            r#"<text x="12" y="22" font-size="14">{}</text>"#,
            escape(&self.title)
        );
        for (i, p) in self.panels.iter().enumerate() {
            let (c, r) = (i % self.cols, i / self.cols);
            p.render(
                &mut svg,
                c as f64 * self.panel_w,
                36.0 + r as f64 * self.panel_h,
                self.panel_w,
                self.panel_h,
            );
        }
        svg.push_str("</svg>\n");
        svg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figure_has_every_panel_and_series() {
        let mut a = Panel::new("a", "t", "y");
        a.series
            .push(Series::new("s1", "#00f", vec![[0.0, 0.0], [1.0, 2.0]]));
        a.vlines.push(0.5);
        let mut b = Panel::new("b<", "t", "y");
        b.equal_aspect = true;
        b.series.push(Series::new("", "#f00", vec![]));
        let svg = Figure::new("fig", vec![a, b], 2).to_svg();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(svg.contains("stroke-dasharray") && svg.contains("b&lt;"));
        assert!(!svg.contains("NaN"));
    }
}
