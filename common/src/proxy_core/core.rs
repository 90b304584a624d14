//! [`ProxyCore`]: the proxy's per-datagram decisions (flow, size, fate, delay, release
//! instant) and all its counters, without I/O; see the module docs of
//! [`crate::proxy_core`] for the call order.

use std::collections::VecDeque;
use std::hash::Hash;

use crate::rtt::{Dir, DropReason, ImpairCounts, Impairments, Link, NetworkDrops, RttPairing};

use super::stats::CoreStats;
use super::{
    DelayRecord, DelaySource, DirCounts, Flow, FlowEvent, FlowId, FlowTable, Origin,
    ProxyCoreConfig, ProxyCoreReport, Transmit,
};

/// A datagram waiting in the release queue.
struct Queued<K> {
    flow: FlowId,
    client: K,
    payload: Vec<u8>,
}

/// The network between clients keyed by `K` and one upstream: flow table, impairments,
/// delays from `D`, the bounded release queue, and the counters.
pub struct ProxyCore<K, D = RttPairing<FlowId>> {
    cfg: ProxyCoreConfig,
    flows: FlowTable<K>,
    impair: Impairments,
    delay: D,
    link: Link<Queued<K>>,
    stats: CoreStats,
    events: VecDeque<FlowEvent<K>>,
    records: VecDeque<DelayRecord>,
    /// Flows with at least one datagram in the release queue.
    busy_flows: usize,
    /// The source of a client and the datagrams a second one source may send
    /// ([`Self::rate_per_source`]), and each source's bucket.
    source_rate: Option<(super::flows::SourceOf<K>, f64)>,
    rates: crate::rate::SourceRate<std::net::IpAddr>,
}

impl<K: Eq + Hash + Clone, D: DelaySource> ProxyCore<K, D> {
    /// An empty core: no flow, nothing queued. `impair` (seeded) decides each datagram's
    /// fate, `delay` its delay.
    pub fn new(cfg: ProxyCoreConfig, impair: Impairments, delay: D) -> Self {
        Self {
            flows: FlowTable::new(cfg.max_flows, cfg.idle_timeout),
            link: Link::new(cfg.queue),
            cfg,
            impair,
            delay,
            stats: CoreStats::default(),
            events: VecDeque::new(),
            records: VecDeque::new(),
            busy_flows: 0,
            source_rate: None,
            rates: crate::rate::SourceRate::new(),
        }
    }

    /// Let one source (`source_of` of a client key) send at most `rate` datagrams a second
    /// (a second's worth at once); beyond it they are dropped as `source_rate` before any
    /// flow, impairment or queue work (netem-proxy: `--max-rate-per-source`). Replies from
    /// upstream are not counted.
    pub fn rate_per_source(mut self, source_of: fn(&K) -> std::net::IpAddr, rate: f64) -> Self {
        self.source_rate = Some((source_of, rate));
        self
    }

    /// Let one source (`source_of` of a client key) hold at most `cap` flows; a new client
    /// of a source at its cap takes the place of that source's least recently active flow
    /// never replied to, or is dropped as `source_flow_cap` if it has none (netem-proxy:
    /// [`super::flows::source_of_addr`], `--max-flows-per-source`). Without it, every key
    /// is a source of its own.
    pub fn cap_per_source(mut self, source_of: fn(&K) -> std::net::IpAddr, cap: usize) -> Self {
        self.flows.cap_per_source(source_of, cap);
        self
    }

    /// A datagram that arrived at `now` (s) from `from`. It is counted, checked (size,
    /// flow table), given its fate and delay, recorded, and queued for release; or
    /// dropped and counted by reason.
    pub fn handle_datagram(&mut self, now: f64, from: Origin<K>, bytes: &[u8]) {
        let dir = from.dir();
        self.stats.received(dir);
        let oversize = bytes.len() > self.cfg.max_datagram;
        let (flow, client) = match from {
            Origin::Client(client) => {
                if let Some((source_of, rate)) = self.source_rate {
                    if !self.rates.take(now, &source_of(&client), rate) {
                        return self.stats.dropped(dir, DropReason::SourceRate);
                    }
                }
                if oversize {
                    return self.stats.dropped(dir, DropReason::Oversize);
                }
                match self.flow_for(now, &client) {
                    Ok(flow) => (flow, client),
                    Err(reason) => return self.stats.dropped(dir, reason),
                }
            }
            Origin::Upstream(flow) => {
                let Some(f) = self.flows.get_mut(flow) else {
                    return self.stats.dropped(dir, DropReason::UnknownFlow);
                };
                f.last_active = now;
                f.replied = true;
                let client = f.client.clone();
                if oversize {
                    return self.stats.dropped(dir, DropReason::Oversize);
                }
                (flow, client)
            }
        };
        self.schedule(now, dir, flow, client, bytes);
    }

    /// The flow of `client`, touched at `now`; or a new one (evicting idle flows for room).
    fn flow_for(&mut self, now: f64, client: &K) -> Result<FlowId, DropReason> {
        if let Some(f) = self.flows.by_client_mut(client) {
            f.last_active = now;
            return Ok(f.id);
        }
        // Before making room in the table: a source at its cap evicts only its own flows.
        let (own, room) = self.flows.make_source_room(client);
        self.evicted(own.into_iter().collect());
        if !room {
            return Err(DropReason::SourceFlowCap);
        }
        let (evicted, room) = self.flows.make_room(now);
        self.evicted(evicted);
        if !room {
            return Err(DropReason::FlowTableFull);
        }
        let flow = self.flows.insert(client.clone(), now);
        self.events.push_back(FlowEvent::Opened {
            flow,
            client: client.clone(),
        });
        Ok(flow)
    }

    fn evicted(&mut self, flows: Vec<Flow<K>>) {
        for f in flows {
            self.delay.forget(f.id);
            self.events.push_back(FlowEvent::Evicted {
                flow: f.id,
                client: f.client,
            });
        }
    }

    fn schedule(&mut self, now: f64, dir: Dir, flow: FlowId, client: K, bytes: &[u8]) {
        let mut drawn = None;
        let mut lost = None;
        let delay = &mut self.delay;
        let copies = self.impair.apply(now, dir, bytes.to_vec(), || {
            match delay.draw(flow, dir, now) {
                Ok(d) => {
                    drawn = Some(d);
                    d.delay
                }
                Err(reason) => {
                    lost = Some(reason);
                    f64::INFINITY
                }
            }
        });
        let copies = match (copies, lost) {
            (Ok(_), Some(reason)) | (Err(reason), _) => return self.stats.dropped(dir, reason),
            (Ok(c), None) => c,
        };
        if let Some(d) = drawn {
            if self.cfg.record {
                self.records.push_back(DelayRecord {
                    t: now,
                    dir,
                    flow,
                    delay: d.delay,
                    rtt: d.rtt,
                });
            }
            self.stats.applied(dir, &d);
        }
        for (at, payload) in copies {
            // Fair share of the release queue (fq_codel's idea, RFC 8290): an eighth is
            // kept for flows holding nothing, and the rest is shared equally among the
            // flows holding datagrams, so one flow's flood leaves room for every other.
            let held = self.flows.get(flow).map_or(0, |f| f.queued);
            let busy = self.busy_flows + usize::from(held == 0);
            let shared = self.cfg.queue - self.cfg.queue / 8;
            let share = (shared / busy.max(1)).max(1);
            if held > 0 && held >= share && share < self.cfg.queue {
                self.stats.dropped(dir, DropReason::FlowShare);
                continue;
            }
            let q = Queued {
                flow,
                client: client.clone(),
                payload,
            };
            // `now` = 0 and `delay` = the absolute instant: the link orders by `at` itself.
            match self.link.handle_datagram(0.0, dir, q, at) {
                Ok(_) => {
                    if let Some(f) = self.flows.get_mut(flow) {
                        f.queued += 1;
                        self.busy_flows += usize::from(f.queued == 1);
                    }
                }
                Err(reason) => self.stats.dropped(dir, reason),
            }
        }
    }

    /// The next datagram due at `now` (its release instant `<= now`), in release order
    /// (ties in arrival order). Call until `None`, send each, report with
    /// [`ProxyCore::handle_sent`].
    pub fn poll_transmit(&mut self, now: f64) -> Option<Transmit<K>> {
        loop {
            let r = self.link.poll_release(now)?;
            let q = r.payload;
            let present = match self.flows.get_mut(q.flow) {
                Some(f) => {
                    f.queued -= 1;
                    self.busy_flows -= usize::from(f.queued == 0);
                    true
                }
                None => false,
            };
            // Only a flow whose upstream socket could not be opened is gone with datagrams
            // still queued (idle flows with queued datagrams are kept).
            if r.dir == Dir::Up && !present {
                self.stats.dropped(Dir::Up, DropReason::SendError);
                continue;
            }
            return Some(Transmit {
                dir: r.dir,
                flow: q.flow,
                client: q.client,
                payload: q.payload,
                at: r.at,
            });
        }
    }

    /// The earliest pending release instant, if anything is queued: call
    /// [`ProxyCore::poll_transmit`] again at that time.
    pub fn poll_timeout(&self) -> Option<f64> {
        self.link.poll_timeout()
    }

    /// The outcome of sending a datagram scheduled for `at`, attempted at `sent_at`:
    /// counted as forwarded (with its release error) or as `send_error`.
    pub fn handle_sent(&mut self, dir: Dir, at: f64, sent_at: f64, ok: bool) {
        self.stats.sent(dir, at, sent_at, ok);
    }

    /// Evict the flows idle at `now` (reported by [`ProxyCore::poll_event`]). The proxy
    /// calls it every second; flows are also evicted when a new one needs room.
    pub fn handle_idle_check(&mut self, now: f64) {
        let ev = self.flows.evict_idle(now);
        self.evicted(ev);
    }

    /// The upstream socket of a flow just [`FlowEvent::Opened`] could not be opened: the
    /// flow is removed (not counted as created) and its queued uplink datagrams are
    /// dropped as `send_error` when due.
    pub fn handle_open_failed(&mut self, flow: FlowId) {
        if let Some(f) = self.flows.cancel(flow) {
            self.busy_flows -= usize::from(f.queued > 0);
            self.delay.forget(flow);
        }
    }

    /// The next change of the flow table, in the order it happened.
    pub fn poll_event(&mut self) -> Option<FlowEvent<K>> {
        self.events.pop_front()
    }

    /// The next applied delay, in scheduling order (only with
    /// [`ProxyCoreConfig::record`]).
    pub fn poll_record(&mut self) -> Option<DelayRecord> {
        self.records.pop_front()
    }

    /// Counters of `dir` so far (the impairment counters are filled in by `finish`; see
    /// [`ProxyCore::impair_counts`]).
    pub fn counts(&self, dir: Dir) -> &DirCounts {
        &self.stats.counts[dir.index()]
    }

    /// Drops of `dir` so far, by reason.
    pub fn drops(&self, dir: Dir) -> &NetworkDrops {
        &self.stats.counts[dir.index()].dropped
    }

    /// Duplicated, corrupted and FIFO-held datagrams of `dir` so far.
    pub fn impair_counts(&self, dir: Dir) -> ImpairCounts {
        self.impair.counts(dir)
    }

    /// The flow table.
    pub fn flows(&self) -> &FlowTable<K> {
        &self.flows
    }

    /// Datagrams waiting for release.
    pub fn queued(&self) -> usize {
        self.link.len()
    }

    /// The delay source.
    pub fn delay_source(&self) -> &D {
        &self.delay
    }

    /// The configuration.
    pub fn config(&self) -> &ProxyCoreConfig {
        &self.cfg
    }

    /// Shut down: everything still queued is dropped as `shutdown`, the flows are cleared,
    /// and the counters become the report. Records not yet polled are lost (poll them
    /// first).
    pub fn finish(mut self) -> ProxyCoreReport {
        for r in self.link.drain() {
            self.stats.dropped(r.dir, DropReason::Shutdown);
        }
        self.flows.clear();
        let [mut up, mut down] = std::mem::take(&mut self.stats.counts);
        for (c, dir) in [(&mut up, Dir::Up), (&mut down, Dir::Down)] {
            c.set_impairments(self.impair.counts(dir), *self.impair.config(dir));
        }
        let mut r = ProxyCoreReport {
            up,
            down,
            flows_created: self.flows.created,
            flows_evicted: self.flows.evicted,
            flows_early_evicted: self.flows.early_evicted,
            flows_source_evicted: self.flows.source_evicted,
            pending_discarded: self.delay.discarded(),
            ..ProxyCoreReport::default()
        };
        self.stats.summarise(&mut r);
        r
    }
}
