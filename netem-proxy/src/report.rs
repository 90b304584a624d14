//! [`ProxyReport`]: what the proxy did, serialised as the `--report-json` file.
//! All durations in seconds.

use std::net::SocketAddr;

use common::proxy_core::ProxyCoreReport;
use common::stats::Summary;
use serde::Serialize;

pub use common::proxy_core::{DelayStats, DirCounts};

use crate::config::ProxyConfig;

/// What the datapath thread hands back when it stops: the core's report and what only the
/// I/O layer knows.
#[derive(Debug, Clone, Default)]
pub struct Finished {
    pub core: ProxyCoreReport,
    /// Wall time the datapath ran (s).
    pub duration_s: f64,
    /// Warm-up datagrams sent through the private socket.
    pub warm_ups: u64,
    /// Lines written to the `--record` file.
    pub record_lines: u64,
    /// Seconds the datapath did not spin, near the kernel's real-time allowance.
    pub spin_off_s: f64,
}

/// The proxy's report.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct ProxyReport {
    /// RTT model label (`builtin:ispace`, `const:0.2369+0.35s`, ...).
    pub rtt_model: String,
    /// RNG seed of the RTT model.
    pub seed: u64,
    /// Split policy label.
    pub split: String,
    /// Constant added to every RTT (s).
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub extra_delay_s: f64,
    /// Listening address.
    pub listen: String,
    /// Upstream address.
    pub upstream: String,
    /// Wall time the proxy ran (s).
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub duration_s: f64,
    /// Client -> upstream.
    pub up: DirCounts,
    /// Upstream -> client.
    pub down: DirCounts,
    pub flows_created: u64,
    pub flows_evicted: u64,
    /// Applied delay statistics (s).
    pub applied_delay_s: DelayStats,
    /// Release error (actual send instant - scheduled instant) over all sent datagrams (s).
    pub release_error_s: Summary,
    /// The same for uplink datagrams only (s).
    pub release_error_up_s: Summary,
    /// The same for downlink datagrams only (s).
    pub release_error_down_s: Summary,
    /// Spin margin of the datapath thread (microseconds).
    pub spin_us: u64,
    /// How long the datapath thread polls for a reply after an upstream release
    /// (microseconds; `--linger-us`).
    pub linger_us: u64,
    /// Warm-up datagrams sent through the datapath's private socket (`--warm-up-us`).
    pub warm_ups: u64,
    /// True if the datapath thread got `SCHED_FIFO` priority.
    pub realtime: bool,
    /// Queued downlink shares discarded because a flow had too many unanswered uplinks.
    pub pending_discarded: u64,
    /// Lines written to the `--record` file (0 without it).
    pub record_lines: u64,
    /// Seconds the `SCHED_FIFO` datapath thread did not spin because its CPU time neared
    /// the kernel's real-time allowance (`kernel.sched_rt_runtime_us`).
    #[serde(default)]
    pub spin_off_s: f64,
}

impl ProxyReport {
    /// The report of a run of `cfg` with the RTT model `rtt_model`, listening on `listen`,
    /// the datapath thread having run with `SCHED_FIFO` if `realtime`.
    pub fn new(
        cfg: &ProxyConfig,
        rtt_model: String,
        listen: SocketAddr,
        realtime: bool,
        done: Finished,
    ) -> Self {
        let c = done.core;
        Self {
            rtt_model,
            seed: cfg.network.seed,
            split: cfg.network.split.to_string(),
            extra_delay_s: cfg.network.extra_delay,
            listen: listen.to_string(),
            upstream: cfg.upstream.to_string(),
            duration_s: done.duration_s,
            up: c.up,
            down: c.down,
            flows_created: c.flows_created,
            flows_evicted: c.flows_evicted,
            applied_delay_s: c.applied_delay_s,
            release_error_s: c.release_error_s,
            release_error_up_s: c.release_error_up_s,
            release_error_down_s: c.release_error_down_s,
            spin_us: cfg.spin_margin.as_micros() as u64,
            linger_us: cfg.linger.as_micros() as u64,
            realtime,
            warm_ups: done.warm_ups,
            pending_discarded: c.pending_discarded,
            record_lines: done.record_lines,
            spin_off_s: done.spin_off_s,
        }
    }

    /// One human-readable line for stderr.
    pub fn summary_line(&self) -> String {
        // A datagram still queued when the proxy stops (the plant's last sample, sent as
        // the run ended) is not a loss: it is counted apart.
        let d = |c: &DirCounts| {
            let at_stop = c.dropped.get(common::rtt::DropReason::Shutdown);
            let mut s = format!(
                "{} received, {} forwarded, {} dropped",
                c.received,
                c.forwarded,
                c.dropped.total() - at_stop
            );
            if at_stop > 0 {
                s.push_str(&format!(", {at_stop} in flight at shutdown"));
            }
            s
        };
        // Per direction: with the default uplink split the downlink's delay is 0, so its
        // "release error" is how long the thread took to forward a datagram it was woken
        // for, not how precisely a delay was served.
        let e = |s: &Summary| format!("p50 {:.1} us p99 {:.1} us", s.p50 * 1e6, s.p99 * 1e6);
        format!(
            "netem-proxy: {} seed {}: up {}; down {}; rtt mean {:.4} s; release error up {}, down {}, max {:.1} us",
            self.rtt_model,
            self.seed,
            d(&self.up),
            d(&self.down),
            self.applied_delay_s.rtt.mean,
            e(&self.release_error_up_s),
            e(&self.release_error_down_s),
            self.release_error_s.max * 1e6
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::rtt::DropReason;

    #[test]
    fn serialises_drops_by_reason() {
        let mut r = ProxyReport::default();
        r.up.dropped.add(DropReason::Oversize);
        let v: serde_json::Value = serde_json::to_value(&r).unwrap();
        assert_eq!(v["up"]["dropped"]["oversize"], 1);
        assert_eq!(v["release_error_s"]["count"], 0);
        assert!(r.summary_line().contains("1 dropped"));
        r.up.dropped.add(DropReason::Shutdown);
        assert!(
            r.summary_line()
                .contains("up 0 received, 0 forwarded, 1 dropped, 1 in flight at shutdown;"),
            "{}",
            r.summary_line()
        );
    }
}
