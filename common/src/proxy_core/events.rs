//! The values that cross the boundary of a [`super::ProxyCore`]: where a datagram came from
//! ([`Origin`]), a datagram to send now ([`Transmit`]), a change of the flow table the I/O
//! layer must follow ([`FlowEvent`]) and one applied delay ([`DelayRecord`], the
//! `--record` CSV line).

use crate::rtt::Dir;

/// Identifier of a flow: assigned in creation order from 0, never reused.
pub type FlowId = u64;

/// Where a datagram handed to [`super::ProxyCore::handle_datagram`] came from; this fixes
/// its direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin<K> {
    /// From this client (a plant): uplink. Its flow is looked up, or created.
    Client(K),
    /// From the upstream (the controller), through this flow: downlink.
    Upstream(FlowId),
}

impl<K> Origin<K> {
    /// `Up` for a client, `Down` for the upstream.
    pub fn dir(&self) -> Dir {
        match self {
            Origin::Client(_) => Dir::Up,
            Origin::Upstream(_) => Dir::Down,
        }
    }
}

/// A datagram due for sending: uplink through flow `flow`'s upstream socket, downlink to
/// `client`.
#[derive(Debug, Clone, PartialEq)]
pub struct Transmit<K> {
    pub dir: Dir,
    pub flow: FlowId,
    pub client: K,
    pub payload: Vec<u8>,
    /// The scheduled release instant (s, caller's clock); report the actual send instant
    /// back with [`super::ProxyCore::handle_sent`].
    pub at: f64,
}

/// A change of the flow table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FlowEvent<K> {
    /// A new flow for `client`: open its upstream socket (or report failure with
    /// [`super::ProxyCore::handle_open_failed`]) before the next `poll_transmit`.
    Opened { flow: FlowId, client: K },
    /// The flow was idle and is gone: close its upstream socket.
    Evicted { flow: FlowId, client: K },
}

/// The delay applied to one scheduled datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DelayRecord {
    /// Arrival instant (s, the `now` it was handed in with); the release is `t + delay`
    /// (later if a rate limit or FIFO order holds it back).
    pub t: f64,
    pub dir: Dir,
    pub flow: FlowId,
    /// Delay applied (s).
    pub delay: f64,
    /// The RTT sample the delay is a share of (s; NaN when the delay source has none).
    pub rtt: f64,
}
