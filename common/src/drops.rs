//! Counters of the datagrams and other inputs the plant and the controller reject, keyed by
//! a static reason name ([`DropCounters`]). What the network between them (netem-proxy, or
//! the simulator's network) drops is counted apart, by [`crate::rtt::DropReason`], in
//! [`crate::rtt::NetworkDrops`].

use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::BTreeMap;

/// Per-reason drop counters. Reasons are short snake_case names (`bad_magic`, `stale`, ...):
/// static names where they are counted, owned ones where a report is read back.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct DropCounters(BTreeMap<Cow<'static, str>, u64>);

impl DropCounters {
    pub fn new() -> Self {
        Self::default()
    }

    /// Count one drop for `reason`.
    pub fn count(&mut self, reason: &'static str) {
        *self.0.entry(Cow::Borrowed(reason)).or_insert(0) += 1;
    }

    /// Add every count of `other`.
    pub fn add(&mut self, other: &DropCounters) {
        for (reason, n) in &other.0 {
            *self.0.entry(reason.clone()).or_insert(0) += n;
        }
    }

    /// Drops counted for `reason`.
    pub fn get(&self, reason: &str) -> u64 {
        self.0.get(reason).copied().unwrap_or(0)
    }

    /// Sum over all reasons.
    pub fn total(&self) -> u64 {
        self.0.values().sum()
    }

    /// Sum over the given reasons.
    pub fn sum_of(&self, reasons: &[&str]) -> u64 {
        reasons.iter().map(|r| self.get(r)).sum()
    }

    pub fn iter(&self) -> impl Iterator<Item = (&str, u64)> + '_ {
        self.0.iter().map(|(k, v)| (k.as_ref(), *v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_by_reason() {
        let mut d = DropCounters::new();
        d.count("stale");
        d.count("stale");
        d.count("bad_magic");
        assert_eq!(d.get("stale"), 2);
        assert_eq!(d.get("bad_magic"), 1);
        assert_eq!(d.get("other"), 0);
        assert_eq!(d.total(), 3);
        assert_eq!(d.sum_of(&["stale", "other"]), 2);
        let text = serde_json::to_string(&d).unwrap();
        assert_eq!(text, r#"{"bad_magic":1,"stale":2}"#);
        let back: DropCounters = serde_json::from_str(&text).unwrap();
        assert_eq!(back, d);
        let mut sum = DropCounters::new();
        sum.add(&d);
        sum.add(&back);
        assert_eq!((sum.get("stale"), sum.total()), (4, 6));
    }
}
