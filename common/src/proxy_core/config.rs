//! [`ProxyCoreConfig`]: the bounds of a [`super::ProxyCore`]. The defaults are
//! netem-proxy's (`--max-flows 1024`, `--idle-timeout 60`, `--queue 4096`,
//! `--max-datagram 2048`, no `--record`); the virtual-time simulator uses them as they are.

/// Limits of the flow table and the release queue, and whether applied delays are kept
/// for [`super::ProxyCore::poll_record`].
#[derive(Debug, Clone, PartialEq)]
pub struct ProxyCoreConfig {
    /// Concurrent flows (client keys); a new client beyond them is dropped as
    /// `flow_table_full` unless an idle flow can be evicted.
    pub max_flows: usize,
    /// A flow with no datagram arriving either way for longer than this (s), and none
    /// waiting in the release queue, is idle and may be evicted.
    pub idle_timeout: f64,
    /// Datagrams waiting for release; more are dropped as `queue_full`.
    pub queue: usize,
    /// Larger datagrams (bytes) are dropped as `oversize`.
    pub max_datagram: usize,
    /// Keep one [`super::DelayRecord`] per scheduled datagram for `poll_record` (off: none
    /// is kept, so a caller that never polls does not grow a buffer).
    pub record: bool,
}

impl Default for ProxyCoreConfig {
    fn default() -> Self {
        Self {
            max_flows: 1024,
            idle_timeout: 60.0,
            queue: 4096,
            max_datagram: 2048,
            record: false,
        }
    }
}
