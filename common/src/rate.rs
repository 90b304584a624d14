//! Token buckets: [`Bucket`], and [`SourceRate`], one bucket per source in a bounded
//! table (the controller's `--source-rate` and netem-proxy's `--max-rate-per-source`). No
//! clock: `now` is the caller's, in seconds.

use std::collections::HashMap;
use std::hash::Hash;

/// Shortest time (s) between two looks, in a full table, for buckets that have refilled.
pub const SWEEP_EVERY: f64 = 0.1;

/// A token bucket of `rate` a second holding at most `rate` (one second's worth).
#[derive(Debug, Clone, Copy)]
pub struct Bucket {
    tokens: f64,
    at: f64,
}

impl Bucket {
    /// A full bucket of `rate`.
    pub fn full(rate: f64) -> Self {
        Self {
            tokens: rate,
            at: f64::NEG_INFINITY,
        }
    }

    /// Refill to `now`; whether anything is left.
    pub fn refill(&mut self, now: f64, rate: f64) -> bool {
        if now > self.at {
            let dt = now - self.at;
            self.tokens = (self.tokens + dt * rate).min(rate);
            self.at = now;
        }
        self.tokens > 0.0
    }

    /// Take `amount` (the bucket may go below zero: a debt refilled before it pays again).
    pub fn spend(&mut self, amount: f64) {
        self.tokens -= amount;
    }

    /// Full again at `now` (nothing to remember).
    pub fn refilled(&self, now: f64, rate: f64) -> bool {
        self.tokens + (now - self.at) * rate >= rate
    }
}

/// Sources whose rate one table follows at once; beyond it, a new source is refused
/// (`source_rate`) until a tracked one has refilled (looked for at most every
/// [`SWEEP_EVERY`]).
pub const SOURCES_TRACKED: usize = 65_536;

/// One token bucket per source, at most [`SOURCES_TRACKED`].
pub struct SourceRate<S> {
    buckets: HashMap<S, Bucket>,
    next_sweep: f64,
}

impl<S: Eq + Hash + Clone> Default for SourceRate<S> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S: Eq + Hash + Clone> SourceRate<S> {
    /// No source tracked yet.
    pub fn new() -> Self {
        Self {
            buckets: HashMap::new(),
            next_sweep: f64::NEG_INFINITY,
        }
    }

    /// Take one datagram of `source` at `now`; false if it is over `rate`.
    pub fn take(&mut self, now: f64, source: &S, rate: f64) -> bool {
        if !self.buckets.contains_key(source) && self.buckets.len() >= SOURCES_TRACKED {
            if now < self.next_sweep {
                return false;
            }
            self.next_sweep = now + SWEEP_EVERY;
            self.buckets.retain(|_, b| !b.refilled(now, rate));
            if self.buckets.len() >= SOURCES_TRACKED {
                return false;
            }
        }
        let b = self
            .buckets
            .entry(source.clone())
            .or_insert_with(|| Bucket::full(rate));
        if !b.refill(now, rate) || b.tokens < 1.0 {
            return false;
        }
        b.spend(1.0);
        true
    }

    #[cfg(test)]
    pub fn tracked(&self) -> usize {
        self.buckets.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bucket_pays_a_second_of_its_rate_then_its_rate() {
        let mut r: SourceRate<u32> = SourceRate::new();
        let taken = (0..2000).filter(|_| r.take(0.0, &1, 1000.0)).count();
        assert_eq!(taken, 1000);
        // 10 ms later: 10 more.
        let later = (0..2000).filter(|_| r.take(0.01, &1, 1000.0)).count();
        assert_eq!(later, 10);
        // Another source has its own.
        assert!(r.take(0.01, &2, 1000.0));
    }

    #[test]
    fn the_table_of_sources_stays_bounded_and_forgets_refilled_ones() {
        let mut r: SourceRate<u32> = SourceRate::new();
        for s in 0..SOURCES_TRACKED as u32 {
            assert!(r.take(0.0, &s, 10.0));
        }
        // Full, none refilled yet: a new source waits.
        assert!(!r.take(0.05, &u32::MAX, 10.0));
        assert_eq!(r.tracked(), SOURCES_TRACKED);
        // A second later every bucket is full again and forgotten.
        assert!(r.take(1.2, &u32::MAX, 10.0));
        assert_eq!(r.tracked(), 1);
    }

    #[test]
    fn a_budget_overdrawn_refills_at_its_rate() {
        let mut b = Bucket::full(0.25);
        assert!(b.refill(0.0, 0.25));
        b.spend(0.5);
        assert!(!b.refill(0.5, 0.25), "0.125 s refilled of 0.25 s owed");
        assert!(b.refill(1.01, 0.25));
    }
}
