//! The counters of a [`super::ProxyCore`] and the report it ends with: per direction the
//! datagrams received and forwarded and every drop by reason ([`DirCounts`]); the delays
//! and RTTs applied and the release errors, in bounded reservoirs; and
//! [`ProxyCoreReport`], what [`super::ProxyCore::finish`] returns (netem-proxy's
//! `ProxyReport` adds what only the I/O layer knows).

use serde::{Deserialize, Serialize};

use crate::reservoir::Reservoir;
use crate::rtt::{AppliedDelay, Dir, DirImpairments, DropReason, ImpairCounts, NetworkDrops};
use crate::stats::Summary;

/// Counters of one direction.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct DirCounts {
    /// Datagrams read from the socket (handed to the core).
    pub received: u64,
    /// Datagrams sent on after their delay.
    pub forwarded: u64,
    /// Datagrams dropped, by reason (`queue_full`, `flow_table_full`, `oversize`,
    /// `send_error`, `unknown_flow`, `shutdown`, `invalid_delay`, the impairments'
    /// `loss`, `burst_loss`, `rate_queue_full`, and `delay_none` from a delay function).
    pub dropped: NetworkDrops,
    /// Datagrams sent twice (`--duplicate`; each adds one to `forwarded`).
    pub duplicated: u64,
    /// Copies sent with one bit flipped (`--corrupt`).
    pub corrupted: u64,
    /// Datagrams held back to keep FIFO order (`--reorder off`).
    pub fifo_held: u64,
    /// The impairments configured for this direction.
    pub impairments: Option<DirImpairments>,
}

impl DirCounts {
    /// Fill in the impairment counters and configuration (`None` if nothing is set).
    pub fn set_impairments(&mut self, n: ImpairCounts, cfg: DirImpairments) {
        self.duplicated = n.duplicated;
        self.corrupted = n.corrupted;
        self.fifo_held = n.fifo_held;
        self.impairments = (!cfg.is_none()).then_some(cfg);
    }
}

/// Summaries of the delays applied.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct DelayStats {
    /// Delays given to uplink datagrams.
    pub up: Summary,
    /// Delays given to downlink datagrams.
    pub down: Summary,
    /// The RTT samples drawn (one per uplink datagram, plus unpaired downlinks).
    pub rtt: Summary,
}

/// What a core did, for the report.
#[derive(Debug, Clone, Default)]
pub struct ProxyCoreReport {
    /// Client -> upstream.
    pub up: DirCounts,
    /// Upstream -> client.
    pub down: DirCounts,
    pub flows_created: u64,
    pub flows_evicted: u64,
    /// Of the evicted, flows never replied to, evicted early for a new flow of a full
    /// table.
    pub flows_early_evicted: u64,
    /// Of the evicted, flows never replied to, evicted for a new flow of their own source
    /// at its cap ([`super::FlowTable::cap_per_source`]).
    pub flows_source_evicted: u64,
    /// Applied delay statistics (s).
    pub applied_delay_s: DelayStats,
    /// Release error (actual send instant - scheduled instant) over all sent datagrams (s).
    pub release_error_s: Summary,
    /// The same for uplink datagrams only (s).
    pub release_error_up_s: Summary,
    /// The same for downlink datagrams only (s).
    pub release_error_down_s: Summary,
    /// Queued downlink shares discarded because a flow had too many unanswered uplinks.
    pub pending_discarded: u64,
}

/// Counters and reservoirs of both directions (`[up, down]`).
#[derive(Debug, Clone, Default)]
pub struct CoreStats {
    pub counts: [DirCounts; 2],
    delays: [Reservoir; 2],
    rtts: Reservoir,
    errors: [Reservoir; 2],
}

impl CoreStats {
    /// One datagram handed in.
    pub fn received(&mut self, dir: Dir) {
        self.counts[dir.index()].received += 1;
    }

    /// One datagram dropped.
    pub fn dropped(&mut self, dir: Dir, reason: DropReason) {
        self.counts[dir.index()].dropped.add(reason);
    }

    /// The delay drawn for one datagram of `dir`.
    pub fn applied(&mut self, dir: Dir, d: &AppliedDelay) {
        self.delays[dir.index()].push(d.delay);
        if dir == Dir::Up || !d.paired {
            self.rtts.push(d.rtt);
        }
    }

    /// A datagram scheduled for `at` was sent at `sent_at` (`ok`), or refused.
    pub fn sent(&mut self, dir: Dir, at: f64, sent_at: f64, ok: bool) {
        if ok {
            self.counts[dir.index()].forwarded += 1;
            self.errors[dir.index()].push((sent_at - at).max(0.0));
        } else {
            self.dropped(dir, DropReason::SendError);
        }
    }

    /// The summaries of the delays and the release errors, into `r`.
    pub fn summarise(&self, r: &mut ProxyCoreReport) {
        r.applied_delay_s = DelayStats {
            up: self.delays[0].summary(),
            down: self.delays[1].summary(),
            rtt: self.rtts.summary(),
        };
        r.release_error_s = Reservoir::summary_of(&[&self.errors[0], &self.errors[1]]);
        r.release_error_up_s = self.errors[0].summary();
        r.release_error_down_s = self.errors[1].summary();
    }
}
