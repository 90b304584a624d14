//! Network Traffic Estimator (NTE, `docs/GSM.md`): a bounded FIFO of the last `window`
//! round-trip times and the deliberately pessimistic estimate `tau_hat = max(median, mean)`.
//!
//! Units: seconds. Non-finite and negative RTTs are ignored (they cannot be delays).

use std::collections::VecDeque;

/// Default FIFO length `N_NTE` (the dissertation does not publish it).
///
/// Ten samples: with the iSpace RTT (about 0.24 s) plus up to one sampling period per
/// stop-and-wait cycle, ten samples span roughly 2.5-3 s of history. That is long enough
/// for the median to ignore isolated spikes (it needs 5 of 10 slow samples to move) and
/// for the mean's standard error to be small (0.0127 s / sqrt(10) = 4 ms, data/README.md),
/// yet short enough that a step in delay (Chapter V's +0.35 s case) is tracked within one
/// window: the mean, and therefore `max(median, mean)`, rises by 1/10 of the step with the
/// very first slow sample, and the median follows after six.
pub const DEFAULT_NTE_WINDOW: usize = 10;

/// Network Traffic Estimator: FIFO of the last `window` RTTs; estimate `max(median, mean)`.
#[derive(Debug, Clone)]
pub struct Nte {
    /// Capacity of the FIFO (at least 1).
    window: usize,
    /// RTTs in arrival order, oldest first (seconds).
    fifo: VecDeque<f64>,
    /// The same values kept sorted ascending, so the median needs no allocation.
    sorted: Vec<f64>,
}

impl Nte {
    /// A new, empty estimator. A `window` of 0 is treated as 1.
    pub fn new(window: usize) -> Self {
        let window = window.max(1);
        Self {
            window,
            fifo: VecDeque::with_capacity(window),
            sorted: Vec::with_capacity(window),
        }
    }

    /// Push one measured RTT (seconds), evicting the oldest when the FIFO is full.
    /// Non-finite or negative values are ignored.
    pub fn handle_rtt(&mut self, rtt: f64) {
        if !rtt.is_finite() || rtt < 0.0 {
            return;
        }
        // Normalise -0.0 (which passes `rtt < 0.0`) so ordering is plain.
        let rtt = if rtt == 0.0 { 0.0 } else { rtt };
        if self.fifo.len() == self.window {
            if let Some(old) = self.fifo.pop_front() {
                // `old` is in `sorted` bit-for-bit; total_cmp finds an equal element.
                if let Ok(i) = self.sorted.binary_search_by(|p| p.total_cmp(&old)) {
                    self.sorted.remove(i);
                }
            }
        }
        self.fifo.push_back(rtt);
        let at = self.sorted.partition_point(|p| p.total_cmp(&rtt).is_lt());
        self.sorted.insert(at, rtt);
    }

    /// `tau_hat = max(median, mean)` of the RTTs in the FIFO, or `None` before any RTT.
    /// The median of an even count is the mean of the two middle values.
    pub fn estimate(&self) -> Option<f64> {
        let median = self.median()?;
        let mean = self.mean()?;
        Some(median.max(mean))
    }

    /// Median of the FIFO (seconds), `None` when empty.
    pub fn median(&self) -> Option<f64> {
        let n = self.sorted.len();
        if n == 0 {
            return None;
        }
        let mid = n / 2;
        if n % 2 == 1 {
            self.sorted.get(mid).copied()
        } else {
            let a = self.sorted.get(mid - 1)?;
            let b = self.sorted.get(mid)?;
            Some(0.5 * (a + b))
        }
    }

    /// Largest RTT in the FIFO (seconds), `None` when empty.
    pub fn max(&self) -> Option<f64> {
        self.sorted.last().copied()
    }

    /// Arithmetic mean of the FIFO (seconds), `None` when empty. Recomputed from the
    /// values each call (no running sum, so no drift).
    pub fn mean(&self) -> Option<f64> {
        if self.fifo.is_empty() {
            return None;
        }
        Some(self.fifo.iter().sum::<f64>() / self.fifo.len() as f64)
    }

    /// FIFO capacity.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Number of RTTs currently held.
    pub fn len(&self) -> usize {
        self.fifo.len()
    }

    /// True before any (valid) RTT.
    pub fn is_empty(&self) -> bool {
        self.fifo.is_empty()
    }

    /// Forget every RTT (new session).
    pub fn clear(&mut self) {
        self.fifo.clear();
        self.sorted.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn empty_has_no_estimate() {
        let n = Nte::new(DEFAULT_NTE_WINDOW);
        assert_eq!(n.estimate(), None);
        assert!(n.is_empty());
    }

    #[test]
    fn median_wins_when_skewed_low() {
        // Values 0.1, 0.1, 0.1, 1.0: median 0.1, mean 0.325 -> mean.
        let mut n = Nte::new(10);
        for r in [0.1, 0.1, 0.1, 1.0] {
            n.handle_rtt(r);
        }
        assert!(close(n.median().unwrap(), 0.1));
        assert!(close(n.mean().unwrap(), 0.325));
        assert!(close(n.estimate().unwrap(), 0.325));
    }

    #[test]
    fn median_wins_when_mean_dragged_down() {
        // 0.0, 0.3, 0.3: median 0.3, mean 0.2 -> median.
        let mut n = Nte::new(10);
        for r in [0.0, 0.3, 0.3] {
            n.handle_rtt(r);
        }
        assert!(close(n.estimate().unwrap(), 0.3));
        // Even count: 0.0, 0.3, 0.3, 0.4 -> median 0.3, mean 0.25.
        n.handle_rtt(0.4);
        assert!(close(n.median().unwrap(), 0.3));
        assert!(close(n.estimate().unwrap(), 0.3));
    }

    #[test]
    fn fifo_evicts_oldest() {
        let mut n = Nte::new(3);
        for r in [5.0, 1.0, 1.0, 1.0] {
            n.handle_rtt(r);
        }
        assert_eq!(n.len(), 3);
        assert!(close(n.estimate().unwrap(), 1.0));
    }

    #[test]
    fn ignores_bad_input() {
        let mut n = Nte::new(4);
        for r in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.1] {
            n.handle_rtt(r);
        }
        assert!(n.is_empty());
        n.handle_rtt(-0.0);
        n.handle_rtt(0.2);
        assert_eq!(n.len(), 2);
        assert!(close(n.estimate().unwrap(), 0.1));
    }

    #[test]
    fn zero_window_acts_as_one() {
        let mut n = Nte::new(0);
        n.handle_rtt(0.3);
        n.handle_rtt(0.2);
        assert_eq!(n.window(), 1);
        assert!(close(n.estimate().unwrap(), 0.2));
    }

    #[test]
    fn matches_naive_reference() {
        // Random stream against a sort-the-window reference.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut n = Nte::new(7);
        let mut hist: Vec<f64> = Vec::new();
        for _ in 0..2000 {
            // Coarse values produce many duplicates, exercising eviction of equal keys.
            let r = (rng.gen_range(0..20) as f64) * 0.01;
            n.handle_rtt(r);
            hist.push(r);
            let w: Vec<f64> = hist.iter().rev().take(7).copied().collect();
            let mut s = w.clone();
            s.sort_by(|a, b| a.total_cmp(b));
            let med = if s.len() % 2 == 1 {
                s[s.len() / 2]
            } else {
                0.5 * (s[s.len() / 2 - 1] + s[s.len() / 2])
            };
            let mean = w.iter().sum::<f64>() / w.len() as f64;
            assert!(close(n.estimate().unwrap(), med.max(mean)));
        }
        n.clear();
        assert_eq!(n.estimate(), None);
    }
}
