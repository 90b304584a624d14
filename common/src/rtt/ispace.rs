//! The builtin `ispace` RTT law: a reconstruction of the measured iSpace RTT histogram
//! (dissertation Chapter V Fig. 9; `data/README.md`), of which only four numbers were
//! published: min 0.2100 s, max 0.2810 s, mean 0.2369 s, std 0.0127 s (right-skewed).
//!
//! Family: a shifted (three-parameter) lognormal, `X = c + exp(mu + s Z)`, `Z ~ N(0, 1)`,
//! truncated to the published `[min, max]` and binned in 1 ms bins (71 bins).
//! The three parameters are pinned by three conditions:
//! 1. equal tails: the untruncated law puts the same mass below `min` as above `max`, so the
//!    published min and max are equally extreme order statistics of one sample
//!    (this gives `mu = (ln(min - c) + ln(max - c)) / 2` in closed form);
//! 2. and 3. the *binned, truncated* law has exactly the published mean and std
//!    (solved by damped Newton iteration on `(c, ln s)`, see [`fit_truncated_lognormal`]).
//!
//! Why not the generalized-exponential (GE) law of the GSM literature: every GE law has
//! skewness >= 1.14, and fitted (truncated, binned) to the published mean/std its mass below
//! `min` is always at least ~13 times lighter than its mass above `max`, so the published
//! `min` would be an implausible sample minimum; the lognormal satisfies all four numbers.
//!
//! The fitted constants are in [`ISPACE_LOGNORMAL`]; a unit test re-runs the fit and checks
//! they are reproduced. Bin weights are rounded to 1e-12 so the CSV text
//! (`data/ispace_rtt_hist.csv`) is identical on every platform.

use super::histogram::{Bin, Histogram};
use super::normal;
use super::RttError;

/// Published iSpace RTT minimum (s).
pub const ISPACE_MIN_S: f64 = 0.2100;
/// Published iSpace RTT maximum (s).
pub const ISPACE_MAX_S: f64 = 0.2810;
/// Published iSpace RTT mean (s).
pub const ISPACE_MEAN_S: f64 = 0.2369;
/// Published iSpace RTT standard deviation (s).
pub const ISPACE_STD_S: f64 = 0.0127;

/// A shifted lognormal `c + exp(mu + sigma Z)` truncated to `[lo, hi)` and binned.
/// Bin edges are integer microseconds so they print exactly (`0.21`, `0.211`, ...).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruncLognormal {
    /// Shift `c` (s): the untruncated law's lower bound.
    pub shift_s: f64,
    /// Location `mu` of `ln(X - c)` (natural log of seconds).
    pub mu: f64,
    /// Scale `sigma` of `ln(X - c)` (dimensionless).
    pub sigma: f64,
    /// Truncation lower bound (microseconds).
    pub lo_us: u32,
    /// Truncation upper bound (microseconds).
    pub hi_us: u32,
    /// Bin width (microseconds); `hi_us - lo_us` must be a multiple of it.
    pub bin_us: u32,
}

/// The fitted parameters of the builtin `ispace` law (see the module doc).
pub const ISPACE_LOGNORMAL: TruncLognormal = TruncLognormal {
    shift_s: 0.176_957_319_084_431_19,
    mu: -2.836_454_631_359_48,
    sigma: 0.217_565_452_250_687_3,
    lo_us: 210_000,
    hi_us: 281_000,
    bin_us: 1_000,
};

impl TruncLognormal {
    /// CDF of the untruncated shifted lognormal at `x` seconds.
    pub fn cdf_untruncated(&self, x: f64) -> f64 {
        if x <= self.shift_s {
            return 0.0;
        }
        normal::cdf(((x - self.shift_s).ln() - self.mu) / self.sigma)
    }

    /// Mass of the untruncated law below `lo` and above `hi`.
    pub fn tail_masses(&self) -> (f64, f64) {
        let lo = f64::from(self.lo_us) / 1e6;
        let hi = f64::from(self.hi_us) / 1e6;
        (self.cdf_untruncated(lo), 1.0 - self.cdf_untruncated(hi))
    }

    /// Bin edges in seconds.
    fn edges(&self) -> Vec<f64> {
        let n = self.bin_count();
        (0..=n)
            .map(|k| f64::from(self.lo_us + k * self.bin_us) / 1e6)
            .collect()
    }

    fn bin_count(&self) -> u32 {
        if self.bin_us == 0 || self.hi_us <= self.lo_us {
            0
        } else {
            (self.hi_us - self.lo_us) / self.bin_us
        }
    }

    /// Bins with normalised probabilities; `round` rounds them to 1e-12.
    fn bins(&self, round: bool) -> Vec<Bin> {
        let edges = self.edges();
        let cdf: Vec<f64> = edges.iter().map(|&x| self.cdf_untruncated(x)).collect();
        let total = cdf[cdf.len() - 1] - cdf[0];
        edges
            .windows(2)
            .zip(cdf.windows(2))
            .map(|(e, f)| {
                let p = (f[1] - f[0]) / total;
                let weight = if round { (p * 1e12).round() / 1e12 } else { p };
                Bin {
                    lo: e[0],
                    hi: e[1],
                    weight,
                }
            })
            .collect()
    }

    /// The binned, truncated law as a [`Histogram`] (weights rounded to 1e-12).
    pub fn histogram(&self) -> Result<Histogram, RttError> {
        if self.bin_count() == 0 || self.sigma.is_nan() || self.sigma <= 0.0 {
            return Err(RttError::Fit(
                "empty bin range or non-positive sigma".into(),
            ));
        }
        Histogram::new(self.bins(true))
    }
}

/// The builtin `ispace` histogram (71 bins of 1 ms on [0.210, 0.281) s).
pub fn ispace_histogram() -> Histogram {
    ISPACE_LOGNORMAL
        .histogram()
        .expect("the builtin iSpace parameters are valid (checked by unit tests)")
}

impl Histogram {
    /// The builtin `ispace` histogram; see [`ispace_histogram`].
    pub fn ispace() -> Histogram {
        ispace_histogram()
    }
}

/// Mean and std of the unrounded binned law for shift `c` and scale `s`, with the
/// equal-tails `mu`. `None` if the parameters are outside the domain.
fn binned_moments(proto: &TruncLognormal, c: f64, s: f64) -> Option<(f64, f64, TruncLognormal)> {
    let lo = f64::from(proto.lo_us) / 1e6;
    let hi = f64::from(proto.hi_us) / 1e6;
    if !(c < lo && s > 0.0 && s.is_finite() && c.is_finite()) {
        return None;
    }
    let mu = 0.5 * ((lo - c).ln() + (hi - c).ln());
    let law = TruncLognormal {
        shift_s: c,
        mu,
        sigma: s,
        ..*proto
    };
    let h = Histogram::new(law.bins(false)).ok()?;
    let st = h.stats();
    Some((st.mean, st.std, law))
}

/// The Newton step at `x` (residual `r`) of `resid`, with a forward-difference Jacobian.
fn newton_step(
    resid: &impl Fn([f64; 2]) -> Option<[f64; 2]>,
    x: [f64; 2],
    r: [f64; 2],
) -> Result<[f64; 2], RttError> {
    let h = [1e-7, 1e-7];
    let mut jac = [[0.0; 2]; 2];
    for j in 0..2 {
        let mut xp = x;
        xp[j] += h[j];
        let rp = resid(xp).ok_or_else(|| RttError::Fit("Jacobian left the domain".into()))?;
        for i in 0..2 {
            jac[i][j] = (rp[i] - r[i]) / h[j];
        }
    }
    let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
    if det == 0.0 || !det.is_finite() {
        return Err(RttError::Fit("singular Jacobian".into()));
    }
    Ok([
        (jac[1][1] * r[0] - jac[0][1] * r[1]) / det,
        (-jac[1][0] * r[0] + jac[0][0] * r[1]) / det,
    ])
}

/// Fit a [`TruncLognormal`] on `[lo_us, hi_us)` with `bin_us` bins whose binned, truncated
/// law has the given `mean` and `std` (seconds), with equal untruncated tails beyond the
/// bounds. Damped Newton on `(c, ln s)` with a finite-difference Jacobian.
pub fn fit_truncated_lognormal(
    lo_us: u32,
    hi_us: u32,
    bin_us: u32,
    mean: f64,
    std: f64,
) -> Result<TruncLognormal, RttError> {
    let proto = TruncLognormal {
        shift_s: 0.0,
        mu: 0.0,
        sigma: 1.0,
        lo_us,
        hi_us,
        bin_us,
    };
    let lo = f64::from(lo_us) / 1e6;
    let hi = f64::from(hi_us) / 1e6;
    if proto.bin_count() == 0 || !(lo < mean && mean < hi && std > 0.0) {
        return Err(RttError::Fit(format!(
            "need lo < mean < hi and std > 0 (lo {lo}, hi {hi}, mean {mean}, std {std})"
        )));
    }
    let resid = |x: [f64; 2]| -> Option<[f64; 2]> {
        let (m, s, _) = binned_moments(&proto, x[0], x[1].exp())?;
        Some([m - mean, s - std])
    };
    let norm = |r: [f64; 2]| r[0].hypot(r[1]);
    let c0 = lo - (mean - lo);
    let mut x = [c0, (std / (mean - c0)).ln()];
    let mut r = resid(x).ok_or_else(|| RttError::Fit("bad starting point".into()))?;
    for _ in 0..100 {
        if norm(r) < 1e-14 {
            let (_, _, law) = binned_moments(&proto, x[0], x[1].exp())
                .ok_or_else(|| RttError::Fit("lost the domain".into()))?;
            return Ok(law);
        }
        let dx = newton_step(&resid, x, r)?;
        let mut step = 1.0;
        loop {
            let xn = [x[0] - step * dx[0], x[1] - step * dx[1]];
            if let Some(rn) = resid(xn) {
                if norm(rn) < norm(r) {
                    x = xn;
                    r = rn;
                    break;
                }
            }
            step *= 0.5;
            if step < 1e-6 {
                // No further decrease is possible: accept if already tight.
                if norm(r) < 1e-12 {
                    let (_, _, law) = binned_moments(&proto, x[0], x[1].exp())
                        .ok_or_else(|| RttError::Fit("lost the domain".into()))?;
                    return Ok(law);
                }
                return Err(RttError::Fit(format!(
                    "line search stalled at residual {}",
                    norm(r)
                )));
            }
        }
    }
    Err(RttError::Fit(format!(
        "no convergence, residual {}",
        norm(r)
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const HALF_MS: f64 = 0.0005;

    #[test]
    fn builtin_exact_stats_match_published_numbers() {
        let s = ispace_histogram().stats();
        assert!((s.min - ISPACE_MIN_S).abs() < HALF_MS, "min {}", s.min);
        assert!((s.max - ISPACE_MAX_S).abs() < HALF_MS, "max {}", s.max);
        assert!((s.mean - ISPACE_MEAN_S).abs() < HALF_MS, "mean {}", s.mean);
        assert!((s.std - ISPACE_STD_S).abs() < HALF_MS, "std {}", s.std);
        // In fact the fit is exact up to the 1e-12 weight rounding.
        assert!((s.mean - ISPACE_MEAN_S).abs() < 1e-9);
        assert!((s.std - ISPACE_STD_S).abs() < 1e-9);
        assert_eq!(ispace_histogram().bins().len(), 71);
    }

    #[test]
    fn builtin_samples_match_published_numbers() {
        let h = ispace_histogram();
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let xs: Vec<f64> = (0..200_000).map(|_| h.sample(&mut rng)).collect();
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!((mean - ISPACE_MEAN_S).abs() < HALF_MS, "mean {mean}");
        assert!((std - ISPACE_STD_S).abs() < HALF_MS, "std {std}");
        let min = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let max = xs.iter().copied().fold(0.0, f64::max);
        assert!(min >= ISPACE_MIN_S && max < ISPACE_MAX_S);
        assert!(min < ISPACE_MIN_S + 0.001 && max > ISPACE_MAX_S - 0.001);
    }

    #[test]
    fn builtin_is_right_skewed_with_equal_tails() {
        let h = ispace_histogram();
        let s = h.stats();
        let m3 = h
            .bins()
            .iter()
            .map(|b| b.weight * (0.5 * (b.lo + b.hi) - s.mean).powi(3))
            .sum::<f64>();
        assert!(m3 > 0.0, "third central moment {m3}");
        assert!(h.quantile(0.5) < s.mean, "median below mean");
        let (below, above) = ISPACE_LOGNORMAL.tail_masses();
        assert!((below - above).abs() < 1e-12, "{below} vs {above}");
        assert!(below > 1e-3 && below < 1e-2);
    }

    #[test]
    fn fit_reproduces_the_shipped_constants() {
        let fit =
            fit_truncated_lognormal(210_000, 281_000, 1_000, ISPACE_MEAN_S, ISPACE_STD_S).unwrap();
        println!("fit: {fit:?} tails {:?}", fit.tail_masses());
        assert!(
            (fit.shift_s - ISPACE_LOGNORMAL.shift_s).abs() < 1e-9,
            "{fit:?}"
        );
        assert!((fit.mu - ISPACE_LOGNORMAL.mu).abs() < 1e-8, "{fit:?}");
        assert!((fit.sigma - ISPACE_LOGNORMAL.sigma).abs() < 1e-8, "{fit:?}");
    }

    #[test]
    fn fit_rejects_impossible_targets() {
        let e = |hi_us, mean, std| {
            fit_truncated_lognormal(210_000, hi_us, 1_000, mean, std)
                .unwrap_err()
                .to_string()
        };
        const NEED: &str = "fit failed: need lo < mean < hi and std > 0";
        // Mean above hi.
        assert_eq!(
            e(281_000, 0.3, 0.01),
            format!("{NEED} (lo 0.21, hi 0.281, mean 0.3, std 0.01)")
        );
        // Zero std.
        assert_eq!(
            e(281_000, 0.25, 0.0),
            format!("{NEED} (lo 0.21, hi 0.281, mean 0.25, std 0)")
        );
        // Empty range (no bins).
        assert_eq!(
            e(210_000, 0.25, 0.01),
            format!("{NEED} (lo 0.21, hi 0.21, mean 0.25, std 0.01)")
        );
    }

    #[test]
    fn shipped_csv_equals_builtin() {
        let shipped = include_str!("../../../data/ispace_rtt_hist.csv");
        assert_eq!(shipped, ispace_histogram().to_csv());
        assert_eq!(
            Histogram::from_csv_str(shipped).unwrap(),
            ispace_histogram()
        );
    }
}
