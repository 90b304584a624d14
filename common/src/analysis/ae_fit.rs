//! QC's look-ahead law fitted to one step's column of the Accumulated-Effect table
//! (`common::analysis::ae`, `docs/EXPERIMENTS.md`): dissertation Eqn. 1 with its clamp,
//! `d0 = max(d_min, d_max / (1 + beta |A|))`, `A = 1 / (2 R_path)` on each circle.

use serde::Serialize;

/// QC's law `d0 = max(d_min, d_max / (1 + beta |A|))` (dissertation Eqn. 1, with its
/// clamp) fitted, per step `s`, to the `d0*` of the circles, with `A = 1 / (2 R_path)`.
/// `d_min` is the smallest circle's `d0*`, the clamp: the law holds its look-ahead there;
/// `d_max` and `beta` are the least squares of `1/d0 = 1/d_max + (beta/d_max) A` over the
/// other circles, where the look-ahead is the unclamped law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DmaxBeta {
    pub s_ugv: f64,
    pub d_max: f64,
    pub beta: f64,
    /// `d0*` of the smallest circle.
    pub d_min: f64,
    /// The fitted law at the smallest circle is at most `d_min` (the clamp is what holds
    /// there, as the reading assumes); false when the unclamped law would be longer.
    pub clamped: bool,
}

/// [`DmaxBeta`] from one step's column; `None` with fewer than two circles beyond the
/// smallest that have a value.
pub fn fit_dmax_beta(s_ugv: f64, r_path: &[f64], d0: &[Option<f64>]) -> Option<DmaxBeta> {
    let mut pts: Vec<(f64, f64)> = r_path
        .iter()
        .zip(d0)
        .filter_map(|(r, d)| d.map(|d| (*r, d)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (&(r_min, d_min), rest) = pts.split_first()?;
    let xy: Vec<(f64, f64)> = rest
        .iter()
        .map(|(r, d)| (1.0 / (2.0 * r), 1.0 / d))
        .collect();
    if xy.len() < 2 {
        return None;
    }
    let n = xy.len() as f64;
    let (sx, sy) = xy.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let d_max = 1.0 / (my - slope * mx);
    let beta = slope * d_max;
    let at_smallest = d_max / (1.0 + beta / (2.0 * r_min));
    Some(DmaxBeta {
        s_ugv,
        d_max,
        beta,
        d_min,
        clamped: at_smallest <= d_min * (1.0 + 1e-9),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dmax_beta_fit_recovers_the_clamped_law() {
        // Chapter V's law on the three larger circles, its d_min on the smallest, where
        // the law (0.0706 m) is below the clamp.
        let (dmax, beta, dmin) = (0.2473, 0.7509, 0.0771);
        let r = [0.15, 0.6, 1.2, 1.8];
        let law = |r: f64| dmax / (1.0 + beta / (2.0 * r));
        let mut d: Vec<Option<f64>> = r.iter().map(|r| Some(law(*r))).collect();
        d[0] = Some(dmin);
        let f = fit_dmax_beta(0.2, &r, &d).unwrap();
        assert!(
            (f.d_max - dmax).abs() < 1e-12 && (f.beta - beta).abs() < 1e-12,
            "{f:?}"
        );
        assert!(f.d_min == dmin && f.clamped, "{f:?}");
        // A smallest cell below the law is reported as not clamped.
        d[0] = Some(0.06);
        assert!(!fit_dmax_beta(0.2, &r, &d).unwrap().clamped);
        // The order of the circles does not matter; two circles are not enough.
        let f2 = fit_dmax_beta(0.2, &[1.8, 0.15, 1.2, 0.6], &[d[3], d[0], d[2], d[1]]).unwrap();
        assert!((f2.beta - beta).abs() < 1e-12 && f2.d_min == 0.06);
        assert!(fit_dmax_beta(0.2, &r[..2], &d[..2]).is_none());
    }
}
