//! The live view's command-line flags, the same for every binary that records: where the
//! Foxglove WebSocket server listens, and which browser pages may open it.

use std::net::SocketAddr;

/// `--live` and `--live-origin`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LiveArgs {
    /// Stream the same channels live to Foxglove: a WebSocket server on this address
    /// (e.g. 127.0.0.1:8765; the plant and the controller each need a port of their own).
    #[arg(long)]
    pub live: Option<SocketAddr>,
    /// An Origin (`scheme://host[:port]`) whose browser pages may open the live view,
    /// besides loopback ones and clients that send none; repeatable (docs/RECORDING.md).
    #[arg(long = "live-origin", value_name = "ORIGIN", value_parser = crate::live_gate::parse_origin)]
    pub live_origin: Vec<String>,
}
