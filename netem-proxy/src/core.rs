//! [`Core`]: what the datapath decides for each datagram, without doing any socket I/O.
//! A received datagram is counted, checked (size, flow table), given its fate and delay
//! by the pure [`Impairments`] + [`Impairer`] pipeline, recorded, and queued in the
//! bounded release [`Link`] (`queue_full` beyond `--queue`). The datapath
//! ([`crate::datapath`]) pops what is due, sends it, and reports each outcome back with
//! [`Core::sent`]; [`Core::finish`] turns the counters into the [`ProxyReport`].

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::Instant;

use common::reservoir::Reservoir;
use common::rtt::{Dir, DropReason, Impairer, Impairments, Link};

use crate::config::ProxyConfig;
use crate::flows::{open_upstream, Flow, FlowTable};
use crate::record::Recorder;
use crate::report::{DelayStats, DirCounts, ProxyReport};

/// Where a released datagram goes.
#[derive(Debug, Clone)]
pub enum Target {
    /// Through this flow's upstream socket (connected to the upstream).
    Upstream(Arc<UdpSocket>),
    /// To this client, through the listening socket.
    Client(SocketAddr),
}

/// A queued datagram and its destination.
#[derive(Debug, Clone)]
pub struct Packet {
    pub target: Target,
    pub payload: Vec<u8>,
}

/// Index of a direction in the `[up, down]` arrays.
pub fn idx(dir: Dir) -> usize {
    match dir {
        Dir::Up => 0,
        Dir::Down => 1,
    }
}

/// A flow the datapath must start watching (its socket was just opened).
pub struct NewFlow {
    pub id: u64,
    pub socket: Arc<UdpSocket>,
}

/// The per-datagram decisions and all counters.
pub struct Core {
    pub cfg: ProxyConfig,
    impairer: Impairer<u64>,
    impair: Impairments,
    recorder: Option<Recorder>,
    pub flows: FlowTable,
    /// Datagrams waiting for their release instant (seconds since `epoch`).
    pub link: Link<Packet>,
    pub epoch: Instant,
    counts: [DirCounts; 2],
    delays: [Reservoir; 2],
    rtts: Reservoir,
    errors: [Reservoir; 2],
    /// Set by [`crate::datapath`] when the thread got `SCHED_FIFO`.
    pub realtime: bool,
    /// Warm-up datagrams the datapath sent through its private socket (`--warm-up-us`).
    pub warm_ups: u64,
}

impl Core {
    /// A core with an empty flow table and release queue; times count from `epoch`.
    pub fn new(
        cfg: ProxyConfig,
        impairer: Impairer<u64>,
        recorder: Option<Recorder>,
        epoch: Instant,
    ) -> Self {
        Self {
            impair: Impairments::new(cfg.impair_up, cfg.impair_down, cfg.seed),
            flows: FlowTable::new(cfg.max_flows, cfg.idle_timeout),
            link: Link::new(cfg.queue),
            cfg,
            impairer,
            recorder,
            epoch,
            counts: [DirCounts::default(), DirCounts::default()],
            delays: [Reservoir::default(), Reservoir::default()],
            rtts: Reservoir::default(),
            errors: [Reservoir::default(), Reservoir::default()],
            realtime: false,
            warm_ups: 0,
        }
    }

    /// Seconds since the epoch.
    pub fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// Forget evicted flows in the impairer (their sockets are the caller's to drop).
    pub fn forget(&mut self, flows: &[Flow]) {
        for f in flows {
            tracing::info!("flow {} evicted (idle)", f.id);
            self.impairer.forget_flow(&f.id);
        }
    }

    fn drop_one(&mut self, dir: Dir, reason: DropReason) {
        self.counts[idx(dir)].dropped.add(reason);
    }

    /// The flow id and socket of `client`, creating the flow (and evicting idle ones for
    /// room) if needed. Evicted flows are pushed onto `evicted`, a new one onto `created`.
    fn flow_for(
        &mut self,
        client: SocketAddr,
        now: Instant,
        evicted: &mut Vec<Flow>,
        created: &mut Vec<NewFlow>,
    ) -> Result<(u64, Arc<UdpSocket>), DropReason> {
        if let Some(f) = self.flows.get_mut(&client) {
            f.last_active = now;
            return Ok((f.id, f.upstream.clone()));
        }
        let (ev, room) = self.flows.make_room(now);
        self.forget(&ev);
        evicted.extend(ev);
        if !room {
            return Err(DropReason::FlowTableFull);
        }
        let sock = match open_upstream(self.cfg.upstream) {
            Ok(s) => Arc::new(s),
            Err(e) => {
                tracing::warn!("cannot open an upstream socket for {client}: {e}");
                return Err(DropReason::SendError);
            }
        };
        let id = self.flows.insert(client, sock.clone(), now);
        tracing::info!("flow {id}: {client} <-> {}", self.cfg.upstream);
        created.push(NewFlow {
            id,
            socket: sock.clone(),
        });
        Ok((id, sock))
    }

    /// A client datagram read at `t` (seconds) / `now`; `truncated` if longer than the
    /// receive slot.
    #[allow(clippy::too_many_arguments)]
    pub fn on_up(
        &mut self,
        t: f64,
        now: Instant,
        from: SocketAddr,
        data: &[u8],
        truncated: bool,
        evicted: &mut Vec<Flow>,
        created: &mut Vec<NewFlow>,
    ) {
        self.counts[0].received += 1;
        if truncated || data.len() > self.cfg.max_datagram {
            return self.drop_one(Dir::Up, DropReason::Oversize);
        }
        match self.flow_for(from, now, evicted, created) {
            Ok((id, sock)) => self.schedule(t, Dir::Up, id, Target::Upstream(sock), data),
            Err(reason) => self.drop_one(Dir::Up, reason),
        }
    }

    /// A reply read at `t` / `now` from the upstream socket of flow `flow`.
    pub fn on_down(&mut self, t: f64, now: Instant, flow: u64, data: &[u8], truncated: bool) {
        self.counts[1].received += 1;
        let Some(f) = self.flows.by_id_mut(flow) else {
            return self.drop_one(Dir::Down, DropReason::UnknownFlow);
        };
        f.last_active = now;
        let client = f.client;
        if truncated || data.len() > self.cfg.max_datagram {
            return self.drop_one(Dir::Down, DropReason::Oversize);
        }
        self.schedule(t, Dir::Down, flow, Target::Client(client), data);
    }

    fn schedule(&mut self, t: f64, dir: Dir, flow: u64, target: Target, data: &[u8]) {
        let mut drawn = None;
        let impairer = &mut self.impairer;
        let copies = self.impair.apply(t, dir, data.to_vec(), || {
            let d = impairer.delay_for(&flow, dir);
            drawn = Some(d);
            d.delay
        });
        let copies = match copies {
            Ok(c) => c,
            Err(reason) => {
                self.counts[idx(dir)].dropped.add_n(reason, 1);
                return;
            }
        };
        if let Some(d) = drawn {
            if let Some(r) = self.recorder.as_mut() {
                r.record(t, dir, flow, d.delay, d.rtt);
            }
            self.delays[idx(dir)].push(d.delay);
            if dir == Dir::Up || !d.paired {
                self.rtts.push(d.rtt);
            }
        }
        for (at, payload) in copies {
            let packet = Packet {
                target: target.clone(),
                payload,
            };
            // `now` = 0 and `delay` = absolute time: the link orders by `at` directly.
            if let Err(reason) = self.link.handle_datagram(0.0, dir, packet, at) {
                self.drop_one(dir, reason);
            }
        }
    }

    /// The outcome of sending a datagram scheduled for `at`, attempted at `sent_at`.
    pub fn sent(&mut self, dir: Dir, at: f64, sent_at: f64, ok: bool) {
        if ok {
            self.counts[idx(dir)].forwarded += 1;
            self.errors[idx(dir)].push((sent_at - at).max(0.0));
        } else {
            self.drop_one(dir, DropReason::SendError);
        }
    }

    /// Drop everything still queued (as `shutdown`), flush the record, build the report.
    pub fn finish(mut self, label: String, listen: SocketAddr) -> ProxyReport {
        let duration_s = self.now();
        for r in self.link.drain() {
            self.drop_one(r.dir, DropReason::Shutdown);
        }
        self.flows.clear();
        let [mut up, mut down] = std::mem::take(&mut self.counts);
        for (c, dir, cfgd) in [
            (&mut up, Dir::Up, self.cfg.impair_up),
            (&mut down, Dir::Down, self.cfg.impair_down),
        ] {
            let n = self.impair.counts(dir);
            c.duplicated = n.duplicated;
            c.corrupted = n.corrupted;
            c.fifo_held = n.fifo_held;
            c.impairments = (!cfgd.is_none()).then_some(cfgd);
        }
        if let Some(r) = self.recorder.as_mut() {
            r.flush();
        }
        let cfg = &self.cfg;
        ProxyReport {
            rtt_model: label,
            seed: cfg.seed,
            split: self.impairer.split_policy().to_string(),
            extra_delay_s: cfg.extra_delay,
            listen: listen.to_string(),
            upstream: cfg.upstream.to_string(),
            duration_s,
            up,
            down,
            flows_created: self.flows.created,
            flows_evicted: self.flows.evicted,
            applied_delay_s: DelayStats {
                up: self.delays[0].summary(),
                down: self.delays[1].summary(),
                rtt: self.rtts.summary(),
            },
            release_error_s: Reservoir::summary_of(&[&self.errors[0], &self.errors[1]]),
            release_error_up_s: self.errors[0].summary(),
            release_error_down_s: self.errors[1].summary(),
            spin_us: cfg.spin_margin.as_micros() as u64,
            linger_us: cfg.linger.as_micros() as u64,
            realtime: self.realtime,
            warm_ups: self.warm_ups,
            pending_discarded: self.impairer.discarded(),
            record_lines: self.recorder.as_ref().map_or(0, |r| r.lines),
        }
    }
}
