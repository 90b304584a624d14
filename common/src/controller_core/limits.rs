//! Bounds on what one session and one source address may take of the controller
//! (docs/RELIABILITY.md, "Under attack"): a handling-time budget per session, a cap on the
//! sessions of one source and a rate limit on the datagrams a source sends outside its
//! sessions. The core reads no clock: the handling time is measured by the caller and
//! handed in ([`super::ControllerCore::charge`]).

use std::collections::HashMap;
use std::hash::Hash;

/// The controller's limits per session and per source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Handling time (s) a session may take per second, and at most at once: a session
    /// whose decisions cost more has its samples dropped (`cpu_budget`) until its
    /// allowance has refilled (so it is answered at the rate its budget pays for).
    pub cpu_budget: f64,
    /// Most unkeyed sessions of one source (an IPv4 address, an IPv6 /64, with
    /// [`super::ControllerCore::set_source_of`]); a new plant of a source at the cap is
    /// dropped (`source_session_cap`).
    pub max_sessions_per_source: usize,
    /// Datagrams a second (and at most at once) a source may send that would open a
    /// session, start an epoch or move a session (first contacts, new plant ids, cookie
    /// requests); beyond it they are dropped (`source_rate`). A session's own samples
    /// are not counted.
    pub source_rate: f64,
}

/// Defaults far above what a legitimate plant takes: the most expensive middleware
/// (`stream`) at the RTT ceiling costs about 1.3 ms a sample on the reference VM, 0.13 s
/// a second at T = 10 ms; a plant opens one session per run.
impl Default for Limits {
    fn default() -> Self {
        Self {
            cpu_budget: 0.25,
            max_sessions_per_source: 1024,
            source_rate: 1000.0,
        }
    }
}

/// A token bucket of `rate` a second holding at most `rate` (one second's worth).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bucket {
    tokens: f64,
    at: f64,
}

impl Bucket {
    pub(crate) fn full(rate: f64) -> Self {
        Self {
            tokens: rate,
            at: f64::NEG_INFINITY,
        }
    }

    /// Refill to `now`; whether anything is left.
    pub(crate) fn refill(&mut self, now: f64, rate: f64) -> bool {
        if now > self.at {
            let dt = now - self.at;
            self.tokens = (self.tokens + dt * rate).min(rate);
            self.at = now;
        }
        self.tokens > 0.0
    }

    pub(crate) fn spend(&mut self, amount: f64) {
        self.tokens -= amount;
    }

    /// Full again at `now` (nothing to remember).
    fn refilled(&self, now: f64, rate: f64) -> bool {
        self.tokens + (now - self.at) * rate >= rate
    }
}

/// Sources whose rate a controller follows at once; beyond it, a new source is refused
/// (`source_rate`) until a tracked one has refilled (looked for at most every
/// [`super::IDLE_SCAN_EVERY`]).
pub const SOURCES_TRACKED: usize = 65_536;

/// One token bucket per source, at most [`SOURCES_TRACKED`].
pub(crate) struct SourceRate<S> {
    buckets: HashMap<S, Bucket>,
    next_sweep: f64,
}

impl<S: Eq + Hash + Clone> SourceRate<S> {
    pub(crate) fn new() -> Self {
        Self {
            buckets: HashMap::new(),
            next_sweep: f64::NEG_INFINITY,
        }
    }

    /// Take one datagram of `source` at `now`; false if it is over `rate`.
    pub(crate) fn take(&mut self, now: f64, source: &S, rate: f64) -> bool {
        if !self.buckets.contains_key(source) {
            if self.buckets.len() >= SOURCES_TRACKED {
                if now < self.next_sweep {
                    return false;
                }
                self.next_sweep = now + super::IDLE_SCAN_EVERY;
                self.buckets.retain(|_, b| !b.refilled(now, rate));
                if self.buckets.len() >= SOURCES_TRACKED {
                    return false;
                }
            }
            self.buckets.insert(source.clone(), Bucket::full(rate));
        }
        let b = self.buckets.get_mut(source).expect("inserted above");
        if !b.refill(now, rate) || b.tokens < 1.0 {
            return false;
        }
        b.spend(1.0);
        true
    }

    #[cfg(test)]
    pub(crate) fn tracked(&self) -> usize {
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
