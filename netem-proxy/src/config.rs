//! Proxy configuration ([`ProxyConfig`]) and the error type ([`ProxyError`]).
//! Configuration problems (bad spec, unreadable file, bad address) are
//! [`ProxyError::Config`] and make the binary exit with code 2; runtime I/O failures are
//! [`ProxyError::Io`] (exit code 1).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use common::proxy_core::ProxyCoreConfig;
use common::rtt::{Impairments, RttSpec};
use common::scenario::NetworkConfig;
use thiserror::Error;

/// Largest UDP payload over IPv4.
pub const MAX_UDP_PAYLOAD: usize = 65_507;

/// Errors of the proxy; each displays as one line naming the problem.
#[derive(Debug, Error)]
pub enum ProxyError {
    /// Bad flags, spec, file or address.
    #[error("{0}")]
    Config(String),
    /// A socket or file operation failed while running.
    #[error("{0}")]
    Io(String),
}

impl ProxyError {
    /// Process exit code: 2 for configuration errors, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            ProxyError::Config(_) => 2,
            ProxyError::Io(_) => 1,
        }
    }
}

/// Everything [`crate::run`] needs besides the listening socket.
#[derive(Debug, Clone)]
pub struct ProxyConfig {
    /// Where client datagrams are forwarded (the controller).
    pub upstream: SocketAddr,
    /// The network to apply: the scenario's RTT law (with the text of its `hist:`/`trace:`
    /// file), extra delay, split, seed, queue and impairments per direction.
    pub network: NetworkConfig,
    /// CSV of applied delays (`--record`).
    pub record: Option<PathBuf>,
    /// Maximum number of concurrent flows (`--max-flows`).
    pub max_flows: usize,
    /// Flows one source IP address (an IPv6 /64) may hold (`--max-flows-per-source`); a new
    /// client address beyond them is dropped as `source_flow_cap`.
    pub max_flows_per_source: usize,
    /// Datagrams a second one source IP address (an IPv6 /64) may send (`--max-rate-per-source`);
    /// more are dropped as `source_rate`.
    pub source_rate: f64,
    /// Larger datagrams are dropped as `oversize` (`--max-datagram`, <= 65507).
    pub max_datagram: usize,
    /// A flow with no traffic either way for this long is evicted (`--idle-timeout`).
    pub idle_timeout: Duration,
    /// The datapath thread stops sleeping this long before a release and spins
    /// (`--spin-us`).
    pub spin_margin: Duration,
    /// After a release upstream, the datapath thread polls for the reply this long
    /// instead of sleeping (`--linger-us`; zero: off).
    pub linger: Duration,
    /// How long before a release onto an idle path the datapath warms the kernel's UDP
    /// path with a private loopback datagram (`--warm-up-us`; zero: off).
    pub warm_lead: Duration,
    /// Ask for `SCHED_FIFO` priority for the datapath thread (best effort;
    /// `--no-realtime` turns it off).
    pub realtime: bool,
}

impl ProxyConfig {
    /// Defaults: the default scenario's network (builtin iSpace RTT, uplink split, seed 1,
    /// queue 4096), 1024 flows, 64 per source IP, 10,000 datagrams a second per source IP, 2048-byte datagrams, 60 s idle timeout, 100 us spin
    /// margin, 50 us linger for a reply, 200 us warm-up lead, real-time datapath thread.
    pub fn new(upstream: SocketAddr) -> Self {
        Self {
            upstream,
            network: NetworkConfig::default(),
            record: None,
            max_flows: 1024,
            max_flows_per_source: 64,
            source_rate: 10_000.0,
            max_datagram: 2048,
            idle_timeout: Duration::from_secs(60),
            spin_margin: Duration::from_micros(100),
            linger: Duration::from_micros(50),
            warm_lead: Duration::from_micros(200),
            realtime: true,
        }
    }

    /// The bounds of the datapath's [`common::proxy_core::ProxyCore`]: `max_flows`,
    /// `idle_timeout`, `queue`, `max_datagram`, and recording on with `record`.
    pub fn core_config(&self) -> ProxyCoreConfig {
        ProxyCoreConfig {
            max_flows: self.max_flows,
            idle_timeout: self.idle_timeout.as_secs_f64(),
            queue: self.network.queue,
            max_datagram: self.max_datagram,
            record: self.record.is_some(),
        }
    }

    /// The impairments of both directions, seeded with the network's seed.
    pub fn impairments(&self) -> Impairments {
        self.network.impairments()
    }

    /// Check the numeric limits.
    pub fn validate(&self) -> Result<(), ProxyError> {
        let bad = |m: String| Err(ProxyError::Config(m));
        if self.max_flows == 0 {
            return bad("--max-flows must be at least 1".into());
        }
        if self.max_flows_per_source == 0 {
            return bad("--max-flows-per-source must be at least 1".into());
        }
        if self.source_rate.is_nan() || self.source_rate < 1.0 {
            return bad(format!(
                "--max-rate-per-source must be at least 1 datagram a second (got {})",
                self.source_rate
            ));
        }
        if self.network.queue == 0 {
            return bad("--queue must be at least 1".into());
        }
        if self.max_datagram == 0 || self.max_datagram > MAX_UDP_PAYLOAD {
            return bad(format!(
                "--max-datagram must be in 1..={MAX_UDP_PAYLOAD} (got {})",
                self.max_datagram
            ));
        }
        if self.idle_timeout.is_zero() {
            return bad("--idle-timeout must be positive".into());
        }
        for (dir, d) in [("up", &self.network.up), ("down", &self.network.down)] {
            d.validate()
                .map_err(|m| ProxyError::Config(format!("{m} ({dir})")))?;
        }
        if self.spin_margin > Duration::from_millis(100) {
            return bad("--spin-us must be at most 100000".into());
        }
        if self.linger > Duration::from_millis(100) {
            return bad("--linger-us must be at most 100000".into());
        }
        if self.warm_lead > Duration::from_millis(100) {
            return bad("--warm-up-us must be at most 100000".into());
        }
        Ok(())
    }
}

/// Read the file named by `spec` (for `hist:` and `trace:`), mapping failures to a
/// configuration error naming the file.
pub fn read_rtt_file(spec: &RttSpec) -> Result<Option<String>, ProxyError> {
    match spec.file() {
        None => Ok(None),
        Some(path) => std::fs::read_to_string(path)
            .map(Some)
            .map_err(|e| ProxyError::Config(format!("cannot read rtt file '{path}': {e}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_limits_are_checked() {
        let up: SocketAddr = "127.0.0.1:9".parse().unwrap();
        let c = ProxyConfig::new(up);
        assert!(c.validate().is_ok());
        for f in [
            |c: &mut ProxyConfig| c.max_flows = 0,
            |c: &mut ProxyConfig| c.max_flows_per_source = 0,
            |c: &mut ProxyConfig| c.source_rate = 0.5,
            |c: &mut ProxyConfig| c.network.queue = 0,
            |c: &mut ProxyConfig| c.max_datagram = 70_000,
            |c: &mut ProxyConfig| c.idle_timeout = Duration::ZERO,
        ] {
            let mut c = ProxyConfig::new(up);
            f(&mut c);
            assert_eq!(c.validate().unwrap_err().exit_code(), 2);
        }
    }

    #[test]
    fn missing_file_is_a_config_error() {
        let e = read_rtt_file(&RttSpec::Hist("/nonexistent/x.csv".into())).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e
            .to_string()
            .starts_with("cannot read rtt file '/nonexistent/x.csv'"));
        assert_eq!(read_rtt_file(&RttSpec::BuiltinIspace).unwrap(), None);
    }
}
