//! The datapath thread: ONE OS thread owns the listening socket and every flow's upstream
//! socket (non-blocking, in one [`Epoll`] set with a [`TimerFd`] for the next release and
//! an [`EventFd`] doorbell for shutdown). Each loop iteration:
//!
//! 1. waits in `epoll_wait`: forever-ish (1 s, for idle eviction) when nothing is queued;
//!    with the timer armed at (next release - spin margin) when the next release is
//!    further away than the margin; not at all (a poll) when it is within the margin, so
//!    the thread spins only over the last `--spin-us` before a due release; not at all
//!    either for `--linger-us` after a release upstream (or until the first reply from
//!    upstream, if sooner), so that reply is read without the thread's wake-up; and
//!    before a release onto a path idle for over 1 ms it wakes `--warm-up-us` earlier
//!    still and sends one byte through a private loopback socket ([`PathWarmer`]), so
//!    the release does not meet a cold kernel path;
//! 2. drains each readable socket with `recvmmsg` ([`RecvBatch`], up to [`BATCH`] per
//!    call, at most [`MAX_BATCHES`] calls per socket per iteration) and hands every
//!    datagram to the [`ProxyCore`] (flow, impairments, delay, queue: every decision) with
//!    its KERNEL arrival instant (`SO_TIMESTAMPNS`, see [`shell::clock::arrival`]) on the
//!    core's clock, so the delay runs from when the datagram reached the proxy's socket
//!    and the proxy's own wake-up is not added to it; a datagram whose delay has already
//!    passed is due at once;
//! 3. after every batch, follows the core's flow events (opens the upstream socket of a
//!    new flow and watches it, unwatches and closes an evicted flow's, [`Upstreams`]),
//!    writes its `--record` lines, and sends everything due with `sendmmsg`
//!    ([`SendBatch::send_all`]), one run of calls per run of datagrams through the same
//!    socket, so a zero-delay datagram leaves in the iteration it arrived in; each outcome
//!    goes back to the core;
//! 4. once a second, asks the core to evict idle flows.
//!
//! A `SCHED_FIFO` thread stops spinning (the margin and the linger) while its CPU time over
//! the kernel's real-time period nears the kernel's allowance ([`RtBudget`]), so real-time
//! throttling never stops it for the rest of a period.
//!
//! The thread owns the sockets and the clock ([`Clock`]: the core's seconds since the
//! proxy started), the core owns the decisions. No locks, channels or cross-thread
//! wake-ups per datagram.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::sync::Arc;
use std::time::Duration;

use common::proxy_core::{source_of_addr, FlowEvent, FlowId, Origin, ProxyCore, Transmit};
use common::rtt::{Dir, RttPairing};
use shell::clock::{arrival, Clock};
use shell::mmsg::{self, RecvBatch, SendBatch};
use shell::rt_budget::{self, RtBudget};
use shell::warm::PathWarmer;

use crate::config::ProxyConfig;
use crate::epoll::{Epoll, EventFd, TimerFd};
use crate::record::Recorder;
use crate::report::Finished;
use crate::upstreams::Upstreams;

/// Datagrams per `recvmmsg` call.
pub const BATCH: usize = 64;
/// `recvmmsg` calls per readable socket per loop iteration (fairness between sockets).
pub const MAX_BATCHES: usize = 8;
/// Seconds between two idle-flow checks.
const IDLE_CHECK: f64 = 1.0;

const LISTEN: u64 = 0;
const TIMER: u64 = 1;
const BELL: u64 = 2;
const FLOW0: u64 = 3;

/// A socket the datapath reads: the listening socket (from clients) or one flow's
/// upstream socket (from the upstream).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    Listen,
    Flow(FlowId),
}

impl Source {
    /// Errors that report an earlier send's ICMP reply (or an interrupted call), not a
    /// failure of this socket.
    fn passing(self, kind: io::ErrorKind) -> bool {
        use io::ErrorKind::*;
        match self {
            Source::Listen => matches!(kind, ConnectionRefused | ConnectionReset | Interrupted),
            Source::Flow(_) => matches!(kind, ConnectionRefused | Interrupted),
        }
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Listen => write!(f, "listening socket"),
            Source::Flow(id) => write!(f, "flow {id}: upstream"),
        }
    }
}

/// The state owned by the datapath thread.
pub struct Datapath {
    core: ProxyCore<SocketAddr>,
    clock: Clock,
    listen: UdpSocket,
    upstreams: Upstreams,
    recorder: Option<Recorder>,
    ep: Epoll,
    timer: TimerFd,
    bell: Arc<EventFd>,
    rb: RecvBatch,
    sb: SendBatch,
    due: Vec<Transmit<SocketAddr>>,
    spin: f64,
    /// Whether the thread may spin now: not near the kernel's real-time allowance.
    budget: RtBudget,
    /// `--linger-us` (s), and until when (core time) the thread polls for a reply.
    linger: f64,
    linger_until: f64,
    /// `--warm-up-us`: the private loopback socket, the lead (s), the release instant last
    /// warmed for and the instant of the last send (core time).
    warmer: Option<PathWarmer>,
    warm_lead: f64,
    warmed_for: f64,
    last_sent: f64,
    armed_for: Option<f64>,
    last_idle_check: f64,
}

/// The socket a datagram leaves through: its flow's upstream socket, or the listening
/// socket towards its client; `None` if the flow has no open socket.
fn fd_of(listen: RawFd, ups: &Upstreams, t: &Transmit<SocketAddr>) -> Option<RawFd> {
    match t.dir {
        Dir::Up => ups.fd(t.flow),
        Dir::Down => Some(listen),
    }
}

/// Receive buffer asked for on the listening socket (the kernel caps it at
/// `net.core.rmem_max`): a burst of clients, or a few ms without the CPU, must not
/// overflow the default ~208 KiB (about 270 small datagrams).
pub const LISTEN_RCVBUF: libc::c_int = 8 << 20;

impl Datapath {
    /// Set up the epoll set around `listen` (made non-blocking) and the core of `cfg` with
    /// its delays from `pairing`; the clock starts now. Returns the datapath and the
    /// doorbell that stops it.
    pub fn new(
        cfg: &ProxyConfig,
        pairing: RttPairing<FlowId>,
        recorder: Option<Recorder>,
        listen: UdpSocket,
    ) -> io::Result<(Self, Arc<EventFd>)> {
        listen.set_nonblocking(true)?;
        mmsg::set_rcvbuf(listen.as_raw_fd(), LISTEN_RCVBUF);
        if let Err(e) = mmsg::enable_timestamps(listen.as_raw_fd()) {
            tracing::warn!("listening socket: no kernel arrival stamps ({e}); using receipt time");
        }
        let ep = Epoll::new(256)?;
        let timer = TimerFd::new()?;
        let bell = Arc::new(EventFd::new()?);
        ep.add(listen.as_raw_fd(), LISTEN)?;
        ep.add(timer.raw(), TIMER)?;
        ep.add(bell.raw(), BELL)?;
        // One byte more than the largest datagram accepted: a longer one arrives truncated
        // to `max_datagram + 1` bytes, which the core drops as `oversize`.
        let slot = cfg.max_datagram + 1;
        let warm_lead = cfg.warm_lead.as_secs_f64();
        let warmer = if warm_lead > 0.0 {
            Some(PathWarmer::new()?)
        } else {
            None
        };
        let dp = Self {
            core: ProxyCore::new(cfg.core_config(), cfg.impairments(), pairing)
                .cap_per_source(source_of_addr, cfg.max_flows_per_source)
                .rate_per_source(source_of_addr, cfg.source_rate),
            clock: Clock::start(),
            listen,
            upstreams: Upstreams::new(cfg.upstream),
            recorder,
            ep,
            timer,
            bell: bell.clone(),
            rb: RecvBatch::with_slot(BATCH, slot),
            sb: SendBatch::with_slot(BATCH, slot),
            due: Vec::with_capacity(BATCH),
            spin: cfg.spin_margin.as_secs_f64(),
            budget: RtBudget::new(None),
            linger: cfg.linger.as_secs_f64(),
            linger_until: f64::NEG_INFINITY,
            warmer,
            warm_lead,
            warmed_for: f64::NAN,
            last_sent: f64::NEG_INFINITY,
            armed_for: None,
            last_idle_check: 0.0,
        };
        Ok((dp, bell))
    }

    /// Run until the doorbell rings; returns the core's report (everything still queued
    /// dropped as `shutdown`, the record flushed) or a fatal error. `realtime`: the thread
    /// runs `SCHED_FIFO`, so it spins only while under the kernel's real-time allowance
    /// ([`RtBudget`]).
    pub fn run(mut self, realtime: bool) -> io::Result<Finished> {
        if realtime {
            self.budget = RtBudget::new(RtBudget::kernel_allowance());
        }
        let mut ready = Vec::with_capacity(256);
        loop {
            rt_budget::sample(&mut self.budget, || self.clock.now());
            let timeout = self.plan_wait()?;
            self.ep.wait(timeout, &mut ready)?;
            for &tok in &ready {
                match tok {
                    LISTEN => self.drain(Source::Listen),
                    TIMER => {
                        self.timer.ack();
                        self.armed_for = None;
                    }
                    BELL => {
                        let _ = self.ep.delete(self.bell.raw());
                        return Ok(self.finish());
                    }
                    t => self.drain(Source::Flow(t - FLOW0)),
                }
            }
            self.release_due();
            let now = self.clock.now();
            if now - self.last_idle_check >= IDLE_CHECK {
                self.last_idle_check = now;
                self.core.handle_idle_check(now);
                self.follow_core();
            }
        }
    }

    fn finish(mut self) -> Finished {
        let duration_s = self.clock.now();
        self.follow_core();
        let record_lines = match self.recorder.as_mut() {
            Some(r) => {
                r.flush();
                r.lines
            }
            None => 0,
        };
        Finished {
            spin_off_s: self.budget.spin_off_s(duration_s),
            core: self.core.finish(),
            duration_s,
            warm_ups: self.warmer.as_ref().map_or(0, |w| w.sent()),
            record_lines,
        }
    }

    /// The `epoll_wait` timeout (ms) for this iteration, arming the timer if needed.
    fn plan_wait(&mut self) -> io::Result<i32> {
        let spin = if self.budget.poll_spin() {
            self.spin
        } else {
            0.0
        };
        if spin > 0.0 && self.clock.now() < self.linger_until {
            return Ok(0);
        }
        let Some(next) = self.core.poll_timeout() else {
            self.timer.disarm()?;
            self.armed_for = None;
            return Ok(1000);
        };
        let now = self.clock.now();
        // Onto a path idle for over shell::warm::IDLE, the thread wakes `warm_lead` earlier, warms
        // the path once (that send itself meets the cold path) and spins from there.
        let idle = self.warmer.is_some() && now - self.last_sent > shell::warm::IDLE.as_secs_f64();
        let wake = next - spin - if idle { self.warm_lead } else { 0.0 };
        // Only ahead of the spin window: a datagram already due is sent, not delayed by it.
        if idle && wake <= now && next - now > spin && self.warmed_for != next {
            if let Some(w) = self.warmer.as_mut() {
                w.warm();
            }
            self.warmed_for = next;
        }
        if wake <= now {
            return Ok(0);
        }
        if self.armed_for != Some(wake) {
            // `wake - now` is positive and finite (the link rejects non-finite instants);
            // cap it so an absurd delay from a trace file cannot overflow a Duration.
            self.timer
                .arm(Duration::from_secs_f64((wake - now).min(1e6)))?;
            self.armed_for = Some(wake);
        }
        Ok(1000)
    }

    /// Read everything waiting on `src`'s socket (at most [`MAX_BATCHES`] batches) and hand
    /// each datagram to the core with its kernel arrival instant, releasing what is due
    /// after every batch.
    fn drain(&mut self, src: Source) {
        let fd = match src {
            Source::Listen => self.listen.as_raw_fd(),
            Source::Flow(id) => match self.upstreams.fd(id) {
                Some(fd) => fd,
                None => return,
            },
        };
        for _ in 0..MAX_BATCHES {
            match self.rb.recv(fd) {
                Ok(n) => {
                    let (t_now, rt) = self.clock.receipt();
                    for d in self.rb.iter() {
                        let t = arrival(t_now, rt, d.stamp_ns);
                        let from = match src {
                            Source::Listen => match d.from {
                                Some(a) => Origin::Client(a),
                                None => continue,
                            },
                            Source::Flow(id) => Origin::Upstream(id),
                        };
                        debug_assert!(
                            !d.truncated || d.bytes.len() > self.core.config().max_datagram
                        );
                        self.core.handle_datagram(t, from, d.bytes);
                    }
                    self.follow_core();
                    if src != Source::Listen && n > 0 {
                        self.linger_until = f64::NEG_INFINITY;
                    }
                    self.release_due();
                    if n < BATCH {
                        return;
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                // An ICMP error for an earlier send through this socket (a client gone; the
                // upstream not listening yet): nothing was lost here; keep reading.
                Err(e) if src.passing(e.kind()) => tracing::debug!("{src}: {e}"),
                Err(e) => {
                    tracing::warn!("{src}: recv failed: {e}");
                    return;
                }
            }
        }
    }

    /// Follow the core's flow events (in order: an evicted flow's socket is unwatched while
    /// still open, so its descriptor number cannot be reused by a new flow first, then
    /// closed) and write its `--record` lines.
    fn follow_core(&mut self) {
        while let Some(ev) = self.core.poll_event() {
            match ev {
                FlowEvent::Opened { flow, client } => match self.upstreams.open(flow) {
                    Ok(fd) => {
                        tracing::info!("flow {flow}: {client} <-> {}", self.upstreams.upstream());
                        if let Err(e) = mmsg::enable_timestamps(fd) {
                            tracing::debug!("flow {flow}: no kernel arrival stamps ({e})");
                        }
                        if let Err(e) = self.ep.add(fd, FLOW0 + flow) {
                            tracing::warn!("flow {flow}: cannot watch its upstream socket: {e}");
                        }
                    }
                    Err(e) => {
                        tracing::warn!("cannot open an upstream socket for {client}: {e}");
                        self.core.handle_open_failed(flow);
                    }
                },
                FlowEvent::Evicted { flow, .. } => {
                    tracing::info!("flow {flow} evicted (idle)");
                    if let Some(s) = self.upstreams.remove(flow) {
                        let _ = self.ep.delete(s.as_raw_fd());
                    }
                }
            }
        }
        if let Some(r) = self.recorder.as_mut() {
            while let Some(d) = self.core.poll_record() {
                r.record(d.t, d.dir, d.flow, d.delay, d.rtt);
            }
        }
    }

    /// Send everything due now, batched per destination socket.
    fn release_due(&mut self) {
        let now = self.clock.now();
        while let Some(t) = self.core.poll_transmit(now) {
            self.due.push(t);
        }
        if self.due.is_empty() {
            return;
        }
        let listen = self.listen.as_raw_fd();
        let due = std::mem::take(&mut self.due);
        let mut i = 0;
        while i < due.len() {
            // One run: consecutive datagrams through the same socket, at most one batch.
            let fd = fd_of(listen, &self.upstreams, &due[i]);
            let mut run = 0;
            if fd.is_some() {
                for t in due[i..]
                    .iter()
                    .take_while(|t| fd_of(listen, &self.upstreams, t) == fd)
                {
                    let queued = match t.dir {
                        Dir::Down => self.sb.push(&t.payload, t.client),
                        Dir::Up => self.sb.push_connected(&t.payload),
                    };
                    if !queued {
                        break;
                    }
                    run += 1;
                }
            }
            let part = &due[i..i + run.max(1)];
            let Some(fd) = fd.filter(|_| run > 0) else {
                // No socket for the flow, or a payload over the slot size: neither can
                // happen (the core keeps a flow while it has datagrams queued and checks
                // sizes); count it, go on.
                self.core
                    .handle_sent(part[0].dir, part[0].at, self.clock.now(), false);
                i += 1;
                continue;
            };
            let sent_at = self.clock.now();
            self.last_sent = sent_at;
            let core = &mut self.core;
            self.sb.send_all(fd, |k, res| {
                if let Err(e) = &res {
                    tracing::debug!("send {} failed: {e}", part[k].dir);
                }
                core.handle_sent(part[k].dir, part[k].at, sent_at, res.is_ok());
            });
            if self.linger > 0.0 && fd != listen {
                self.linger_until = sent_at + self.linger;
            }
            i += run;
        }
        self.due = due;
        self.due.clear();
    }
}
