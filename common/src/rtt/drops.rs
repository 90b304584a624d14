//! Why the network dropped a datagram ([`DropReason`]) and the per-reason counters of one
//! direction ([`NetworkDrops`]), shared by netem-proxy's report and the virtual-time
//! simulator. Not to be confused with [`proto::drops::DropCounters`]: those count the
//! inputs the plant and the controller reject (`bad_magic`, `stale`, ...), these the
//! datagrams the network between them lost.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// Why the network dropped a datagram. Every drop of [`crate::proxy_core::ProxyCore`] has
/// one of these; [`super::Link`] itself produces `QueueFull` and `InvalidDelay`,
/// [`super::Impairments`] `Loss`, `BurstLoss` and `RateQueueFull`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum DropReason {
    /// The link already held `capacity` datagrams.
    QueueFull,
    /// `now + delay` was not a finite time, or the delay was negative.
    InvalidDelay,
    /// A new flow was needed but the flow table was full.
    FlowTableFull,
    /// The datagram exceeded the configured maximum size.
    Oversize,
    /// The operating system refused to send it (or to open the flow's upstream socket).
    SendError,
    /// A reply arrived for a flow that had already been evicted.
    UnknownFlow,
    /// Still queued when the proxy shut down.
    Shutdown,
    /// Random loss (`--loss`).
    Loss,
    /// Gilbert-Elliott bursty loss (`--gilbert`).
    BurstLoss,
    /// The rate limiter's queue was full (`--rate-queue`).
    RateQueueFull,
    /// The delay source gave no delay: a simulator's delay function losing the datagram.
    DelayNone,
    /// A time-indexed delay law lost it at its send instant: a ping log's timeout, an outage
    /// of `builtin:regimes`.
    LawLoss,
    /// The datagram's flow already held its fair share of the release queue
    /// ([`crate::proxy_core::ProxyCore`]).
    FlowShare,
    /// A new flow was needed but its source (a client's IP address) already held its cap of
    /// flows, all answered or busy ([`crate::proxy_core::FlowTable::cap_per_source`]).
    SourceFlowCap,
    /// The datagram's source (a client's IP address) had sent its rate's worth already
    /// ([`crate::proxy_core::ProxyCore::rate_per_source`]).
    SourceRate,
}

impl DropReason {
    /// Snake-case name used in reports (`queue_full`, ...).
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::QueueFull => "queue_full",
            Self::InvalidDelay => "invalid_delay",
            Self::FlowTableFull => "flow_table_full",
            Self::Oversize => "oversize",
            Self::SendError => "send_error",
            Self::UnknownFlow => "unknown_flow",
            Self::Shutdown => "shutdown",
            Self::Loss => "loss",
            Self::BurstLoss => "burst_loss",
            Self::RateQueueFull => "rate_queue_full",
            Self::DelayNone => "delay_none",
            Self::LawLoss => "law_loss",
            Self::FlowShare => "flow_share",
            Self::SourceFlowCap => "source_flow_cap",
            Self::SourceRate => "source_rate",
        }
    }
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Datagrams the network dropped in one direction, keyed by reason name (serialises as a
/// JSON object, e.g. `{"loss":3,"queue_full":1}`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct NetworkDrops(pub BTreeMap<String, u64>);

impl NetworkDrops {
    /// Count one drop.
    pub fn add(&mut self, reason: DropReason) {
        self.add_n(reason.as_str(), 1);
    }

    /// Add `n` drops under `name`.
    pub fn add_n(&mut self, name: &str, n: u64) {
        if n > 0 {
            *self.0.entry(name.to_string()).or_insert(0) += n;
        }
    }

    /// Drops for `reason`.
    pub fn get(&self, reason: DropReason) -> u64 {
        self.0.get(reason.as_str()).copied().unwrap_or(0)
    }

    /// All drops.
    pub fn total(&self) -> u64 {
        self.0.values().sum()
    }

    /// Add every counter of `other`.
    pub fn merge(&mut self, other: &NetworkDrops) {
        for (k, v) in &other.0 {
            self.add_n(k, *v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_serialise_by_name() {
        let mut d = NetworkDrops::default();
        d.add(DropReason::Oversize);
        d.add(DropReason::Oversize);
        let mut e = NetworkDrops::default();
        e.add(DropReason::SendError);
        d.merge(&e);
        assert_eq!(
            serde_json::to_string(&d).unwrap(),
            r#"{"oversize":2,"send_error":1}"#
        );
        assert_eq!((d.get(DropReason::Oversize), d.total()), (2, 3));
        assert_eq!(DropReason::DelayNone.to_string(), "delay_none");
    }
}
