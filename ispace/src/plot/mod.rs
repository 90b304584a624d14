//! Self-contained SVG figures: line panels arranged in a grid ([`Figure`]), the
//! trajectory-against-path panel ([`trajectory`]), heat maps and contour plots ([`heat`]). No dependencies; every figure is a string.

pub mod heat;
pub mod line;
pub mod trajectory;

pub use heat::{heatmap, Grid};
pub use line::{Figure, Panel, Series};

/// Escape text for SVG.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// "Nice" tick values covering `[lo, hi]` (about `n` of them).
pub fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let mut out = Vec::new();
    for i in first.. {
        let t = i as f64 * step;
        if t > hi + 1e-9 * step || out.len() >= 100 {
            break;
        }
        // Round away float noise (0.6000000000000001 -> 0.6).
        out.push(format!("{t:.10e}").parse().unwrap_or(t));
    }
    out
}

/// Format a tick label compactly.
pub fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

/// Three significant digits.
pub fn fmt_sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return fmt_tick(v);
    }
    let digits = (2 - v.abs().log10().floor() as i32).clamp(0, 8) as usize;
    fmt_tick(format!("{v:.digits$}").parse().unwrap_or(v))
}

/// A plot area in an SVG (its rectangle's corner `left`, `top` and height `h`, the margins
/// `ml`, `mt`, the area's size `pw` x `ph`) and the data range it shows: the one mapping
/// from data to pixels of the line panels and the heat maps.
pub(crate) struct Frame {
    pub(crate) left: f64,
    pub(crate) top: f64,
    pub(crate) h: f64,
    pub(crate) ml: f64,
    pub(crate) mt: f64,
    pub(crate) pw: f64,
    pub(crate) ph: f64,
    pub(crate) x0: f64,
    pub(crate) x1: f64,
    pub(crate) y0: f64,
    pub(crate) y1: f64,
}

impl Frame {
    pub(crate) fn sx(&self, x: f64) -> f64 {
        self.left + self.ml + (x - self.x0) / (self.x1 - self.x0) * self.pw
    }

    pub(crate) fn sy(&self, y: f64) -> f64 {
        self.top + self.mt + (self.y1 - y) / (self.y1 - self.y0) * self.ph
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_cover_the_range_with_round_steps() {
        assert_eq!(ticks(0.0, 1.0, 5), vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        let t = ticks(-0.13, 2.7, 4);
        assert!(t[0] >= -0.13 && *t.last().unwrap() <= 2.7 && t.len() >= 3);
        assert_eq!(fmt_tick(0.25), "0.25");
        assert_eq!(fmt_tick(2.0), "2");
        assert_eq!(fmt_sig(44.1957), "44.2");
        assert_eq!(fmt_sig(0.19758), "0.198");
        assert_eq!(escape("a<b"), "a&lt;b");
    }
}
