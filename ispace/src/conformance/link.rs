//! The tester's end of the conversation: one loopback UDP socket, the tester's own clock
//! (nanoseconds since it started), and the key, if any, that seals what it sends and
//! opens what it receives.

use proto::auth::{self, Key};
use proto::wire::{self, DecodeError, Packet, MAX_DATAGRAM};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Longest wait for an answer the peer owes (s): far beyond any loopback round trip.
pub const ANSWER_WAIT: Duration = Duration::from_secs(1);
/// The shortest time the peer must stay silent after a datagram it must drop; the window
/// is four times the longest round trip seen if that is longer ([`Link::silence`]).
pub const SILENCE: Duration = Duration::from_millis(100);

/// A datagram received from the peer, with its arrival on the tester's clock.
#[derive(Debug, Clone)]
pub struct Received {
    pub bytes: Vec<u8>,
    pub at: Instant,
}

pub struct Link {
    socket: UdpSocket,
    /// Where datagrams go; only datagrams from here count as the peer's.
    peer: Option<SocketAddr>,
    key: Option<Arc<Key>>,
    /// The controller's cookie (§20), sent with every sealed sample once given.
    cookie: Option<proto::cookie::Cookie>,
    origin: Instant,
    /// Datagrams from other addresses, ignored.
    pub strangers: u64,
    /// Datagrams from the peer.
    pub heard: u64,
    /// Longest round trip seen ([`Link::saw_round_trip`]).
    longest: Duration,
}

impl Link {
    pub fn new(socket: UdpSocket, peer: Option<SocketAddr>, key: Option<Arc<Key>>) -> Self {
        Self {
            socket,
            peer,
            key,
            cookie: None,
            origin: Instant::now(),
            strangers: 0,
            heard: 0,
            longest: Duration::ZERO,
        }
    }

    /// Note a round trip (a datagram sent and its answer received).
    pub fn saw_round_trip(&mut self, d: Duration) {
        self.longest = self.longest.max(d);
    }

    /// How long to wait for an answer the peer must not give: [`SILENCE`], or four times
    /// the longest round trip seen.
    pub fn silence(&self) -> Duration {
        SILENCE.max(self.longest * 4)
    }

    /// The tester's own address (`?` if the socket cannot tell).
    pub fn local_addr(&self) -> String {
        self.socket
            .local_addr()
            .map_or_else(|_| "?".into(), |a| a.to_string())
    }

    /// The peer's address (the one given, or the first that sent).
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    pub fn key(&self) -> Option<&Key> {
        self.key.as_deref()
    }

    pub fn keyed(&self) -> bool {
        self.key.is_some()
    }

    /// Nanoseconds on the tester's clock at `at`.
    pub fn ns(&self, at: Instant) -> u64 {
        at.saturating_duration_since(self.origin).as_nanos() as u64
    }

    /// Nanoseconds on the tester's clock now (at least 1).
    pub fn now_ns(&self) -> u64 {
        self.ns(Instant::now()).max(1)
    }

    /// `p` as this link sends it: encoded, and sealed with the key if there is one.
    pub fn wire(&self, p: &Packet) -> Vec<u8> {
        let mut b = Vec::with_capacity(MAX_DATAGRAM);
        wire::encode(p, &mut b);
        if let Some(k) = &self.key {
            auth::seal_with_cookie(k, self.cookie.as_ref(), &mut b);
        }
        b
    }

    /// Keyed: if `got` is a cookie reply (§20) to this plant, keep its cookie and return
    /// `sent` (a sealed sample) sealed again with it, to be sent instead.
    pub fn take_cookie(&mut self, got: &[u8], sent: &[u8]) -> Option<Vec<u8>> {
        let key = self.key.as_deref()?;
        let sealed = wire::SENSOR_LEN + auth::TAG_LEN;
        if !proto::cookie::is_reply(got)
            || (sent.len() != sealed && sent.len() != sealed + proto::cookie::COOKIE_LEN)
        {
            return None;
        }
        let reply = proto::cookie::open_reply(key, got).ok()?;
        self.cookie = Some(reply.cookie);
        let mut b = sent[..wire::SENSOR_LEN].to_vec();
        b[4] = wire::PROTOCOL_VERSION;
        auth::seal_with_cookie(key, self.cookie.as_ref(), &mut b);
        Some(b)
    }

    /// Send raw bytes to the peer; the instant they left.
    pub fn send_bytes(&self, bytes: &[u8]) -> Instant {
        let at = Instant::now();
        if let Some(p) = self.peer {
            // A send error (ICMP from a peer not up) shows up as a missing answer.
            let _ = self.socket.send_to(bytes, p);
        }
        at
    }

    /// Decode a datagram as this link's receiver would.
    pub fn open(&self, bytes: &[u8]) -> Result<Packet, DecodeError> {
        auth::decode(self.key.as_deref(), bytes)
    }

    /// The next datagram from the peer within `wait` (the first one from anywhere, which
    /// becomes the peer, if there is none yet).
    pub fn recv(&mut self, wait: Duration) -> Option<Received> {
        let end = Instant::now() + wait;
        let mut buf = [0u8; 2048];
        loop {
            let left = end.checked_duration_since(Instant::now())?;
            if left.is_zero() {
                return None;
            }
            self.socket.set_read_timeout(Some(left)).ok()?;
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => {
                    let at = Instant::now();
                    match self.peer {
                        Some(p) if p != from => self.strangers += 1,
                        _ => {
                            self.peer = Some(from);
                            self.heard += 1;
                            return Some(Received {
                                bytes: buf[..n].to_vec(),
                                at,
                            });
                        }
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return None
                }
                // ICMP errors reported on the socket: keep listening until the deadline.
                Err(_) => {}
            }
        }
    }

    /// Drop whatever the peer sent that nobody waited for.
    pub fn drain(&mut self) {
        while self.recv(Duration::from_millis(1)).is_some() {}
    }
}

/// Seconds between two instants, for details.
pub fn ms(d: Duration) -> String {
    format!("{:.1} ms", d.as_secs_f64() * 1e3)
}
