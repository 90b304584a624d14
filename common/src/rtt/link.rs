//! [`Link`]: the bounded release-time scheduler of the network, the one event queue of
//! [`crate::proxy_core::ProxyCore`] (so of netem-proxy's datapath and of the virtual-time
//! simulator [`crate::sim`] alike). A datagram handed in at `now` with `delay` is released
//! at `now + delay`; releases come out in release-time order, ties in arrival order (FIFO).
//! Capacity is bounded: a datagram arriving when the link holds `capacity` datagrams is
//! dropped ([`DropReason::QueueFull`]), and one whose release time is not finite or before
//! `now` too ([`DropReason::InvalidDelay`]); both are counted in [`Link::drops`].
//!
//! Call order: `handle_datagram(now, ...)` in; `poll_release(now)` (or `poll_transmit`)
//! out until it returns `None`; then `poll_timeout()` is the next instant anything is due.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::{Dir, DropReason, NetworkDrops};

/// A datagram leaving the link.
#[derive(Debug, Clone, PartialEq)]
pub struct Released<P> {
    /// Its scheduled release time (s, caller's clock).
    pub at: f64,
    pub dir: Dir,
    pub payload: P,
}

struct Entry<P> {
    at: f64,
    seq: u64,
    dir: Dir,
    payload: P,
}

impl<P> PartialEq for Entry<P> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl<P> Eq for Entry<P> {}
impl<P> PartialOrd for Entry<P> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl<P> Ord for Entry<P> {
    /// Reversed so that `BinaryHeap` (a max-heap) pops the earliest `(at, seq)` first.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .at
            .total_cmp(&self.at)
            .then_with(|| other.seq.cmp(&self.seq))
    }
}

/// Bounded release-time scheduler; `P` is the payload (`Vec<u8>`, or anything).
pub struct Link<P = Vec<u8>> {
    heap: BinaryHeap<Entry<P>>,
    seq: u64,
    capacity: usize,
    drops: NetworkDrops,
}

impl<P> Link<P> {
    /// A link holding at most `capacity` datagrams (0 drops everything).
    pub fn new(capacity: usize) -> Self {
        Self {
            heap: BinaryHeap::new(),
            seq: 0,
            capacity,
            drops: NetworkDrops::default(),
        }
    }

    /// Schedule `payload` for release at `now + delay`. Returns the release time, or the
    /// drop reason (also counted in [`Link::drops`]).
    pub fn handle_datagram(
        &mut self,
        now: f64,
        dir: Dir,
        payload: P,
        delay: f64,
    ) -> Result<f64, DropReason> {
        let at = now + delay;
        if !(at.is_finite() && delay >= 0.0) {
            self.drops.add(DropReason::InvalidDelay);
            return Err(DropReason::InvalidDelay);
        }
        if self.heap.len() >= self.capacity {
            self.drops.add(DropReason::QueueFull);
            return Err(DropReason::QueueFull);
        }
        self.heap.push(Entry {
            at,
            seq: self.seq,
            dir,
            payload,
        });
        self.seq += 1;
        Ok(at)
    }

    /// Earliest pending release time, if any.
    pub fn poll_timeout(&self) -> Option<f64> {
        self.heap.peek().map(|e| e.at)
    }

    /// The next datagram due at `now` (release time <= now), with its scheduled time.
    pub fn poll_release(&mut self, now: f64) -> Option<Released<P>> {
        if self.heap.peek()?.at <= now {
            let e = self.heap.pop()?;
            Some(Released {
                at: e.at,
                dir: e.dir,
                payload: e.payload,
            })
        } else {
            None
        }
    }

    /// The next datagram due at `now`, as `(direction, payload)`.
    pub fn poll_transmit(&mut self, now: f64) -> Option<(Dir, P)> {
        self.poll_release(now).map(|r| (r.dir, r.payload))
    }

    /// Remove everything still queued (e.g. at shutdown), in release order.
    pub fn drain(&mut self) -> Vec<Released<P>> {
        let mut out = Vec::with_capacity(self.heap.len());
        while let Some(e) = self.heap.pop() {
            out.push(Released {
                at: e.at,
                dir: e.dir,
                payload: e.payload,
            });
        }
        out
    }

    /// Datagrams currently queued.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// True when nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// The configured capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Drops counted by this link (`queue_full`, `invalid_delay`).
    pub fn drops(&self) -> &NetworkDrops {
        &self.drops
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn releases_in_time_order_ties_fifo() {
        let mut l: Link<u32> = Link::new(10);
        l.handle_datagram(0.0, Dir::Up, 1, 0.3).unwrap();
        l.handle_datagram(0.0, Dir::Down, 2, 0.1).unwrap();
        l.handle_datagram(0.1, Dir::Up, 3, 0.0).unwrap(); // tie with 2 at 0.1, arrived later
        l.handle_datagram(0.05, Dir::Up, 4, 0.2).unwrap(); // 0.25
        assert_eq!(l.poll_timeout(), Some(0.1));
        assert_eq!(l.poll_transmit(0.09), None);
        assert_eq!(l.poll_transmit(0.1), Some((Dir::Down, 2)));
        assert_eq!(l.poll_transmit(0.1), Some((Dir::Up, 3)));
        assert_eq!(l.poll_transmit(0.1), None);
        assert_eq!(l.poll_timeout(), Some(0.25));
        let r = l.poll_release(1.0).unwrap();
        assert_eq!((r.at, r.payload), (0.25, 4));
        assert_eq!(l.poll_transmit(1.0), Some((Dir::Up, 1)));
        assert!(l.is_empty());
        assert_eq!(l.poll_timeout(), None);
    }

    #[test]
    fn many_equal_times_stay_fifo() {
        let mut l: Link<u32> = Link::new(1000);
        for i in 0..500 {
            l.handle_datagram(1.0, Dir::Up, i, 0.5).unwrap();
        }
        let out: Vec<u32> = std::iter::from_fn(|| l.poll_transmit(2.0).map(|x| x.1)).collect();
        assert_eq!(out, (0..500).collect::<Vec<_>>());
    }

    #[test]
    fn bounded_capacity_counts_drops() {
        let mut l: Link<u8> = Link::new(2);
        assert!(l.handle_datagram(0.0, Dir::Up, 0, 1.0).is_ok());
        assert!(l.handle_datagram(0.0, Dir::Up, 1, 1.0).is_ok());
        assert_eq!(
            l.handle_datagram(0.0, Dir::Up, 2, 1.0),
            Err(DropReason::QueueFull)
        );
        assert_eq!(
            l.handle_datagram(0.0, Dir::Up, 3, f64::NAN),
            Err(DropReason::InvalidDelay)
        );
        assert_eq!(
            l.handle_datagram(0.0, Dir::Up, 3, -1.0),
            Err(DropReason::InvalidDelay)
        );
        assert_eq!(l.drops().get(DropReason::QueueFull), 1);
        assert_eq!(l.drops().get(DropReason::InvalidDelay), 2);
        assert_eq!(l.drops().total(), 3);
        // Space frees up after a release.
        assert!(l.poll_transmit(1.0).is_some());
        assert!(l.handle_datagram(1.0, Dir::Down, 4, 0.0).is_ok());
        assert_eq!(l.drain().len(), 2);
        let mut zero: Link<u8> = Link::new(0);
        assert_eq!(
            zero.handle_datagram(0.0, Dir::Up, 0, 0.0),
            Err(DropReason::QueueFull)
        );
    }
}
