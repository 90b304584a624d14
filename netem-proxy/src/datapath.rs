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
//!    datagram to the [`Core`] (impairments, delay, queue) with its KERNEL arrival instant
//!    (`SO_TIMESTAMPNS`, see [`shell::clock::arrival`]), so the delay runs from when the datagram reached
//!    the proxy's socket and the proxy's own wake-up is not added to it; a datagram whose
//!    delay has already passed is due at once;
//! 3. after every batch, sends everything due with `sendmmsg` ([`SendBatch::send_all`]),
//!    one run of calls per run of datagrams through the same socket, so a zero-delay
//!    datagram leaves in the iteration it arrived in.
//!
//! No locks, channels or cross-thread wake-ups per datagram.

use std::io;
use std::net::UdpSocket;
use std::os::fd::{AsRawFd, RawFd};
use std::sync::Arc;
use std::time::{Duration, Instant};

use shell::clock::{arrival, receipt};

use common::rtt::Released;

use crate::core::{Core, NewFlow, Packet, Target};
use crate::epoll::{Epoll, EventFd, TimerFd};
use crate::flows::Flow;
use shell::mmsg::{self, RecvBatch, SendBatch};
use shell::warm::PathWarmer;

/// Datagrams per `recvmmsg` call.
pub const BATCH: usize = 64;
/// `recvmmsg` calls per readable socket per loop iteration (fairness between sockets).
pub const MAX_BATCHES: usize = 8;

const LISTEN: u64 = 0;
const TIMER: u64 = 1;
const BELL: u64 = 2;
const FLOW0: u64 = 3;

/// A socket the datapath reads: the listening socket (from clients) or one flow's
/// upstream socket (from the upstream).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    Listen,
    Flow(u64),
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
    core: Core,
    listen: UdpSocket,
    ep: Epoll,
    timer: TimerFd,
    bell: Arc<EventFd>,
    rb: RecvBatch,
    sb: SendBatch,
    due: Vec<Released<Packet>>,
    evicted: Vec<Flow>,
    created: Vec<NewFlow>,
    spin: f64,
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
    last_evict: Instant,
}

fn fd_of(listen: RawFd, p: &Packet) -> RawFd {
    match &p.target {
        Target::Upstream(s) => s.as_raw_fd(),
        Target::Client(_) => listen,
    }
}

/// Receive buffer asked for on the listening socket (the kernel caps it at
/// `net.core.rmem_max`): a burst of clients, or a few ms without the CPU, must not
/// overflow the default ~208 KiB (about 270 small datagrams).
pub const LISTEN_RCVBUF: libc::c_int = 8 << 20;

impl Datapath {
    /// Set up the epoll set around `listen` (made non-blocking). Returns the datapath and
    /// the doorbell that stops it.
    pub fn new(core: Core, listen: UdpSocket) -> io::Result<(Self, Arc<EventFd>)> {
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
        let slot = core.cfg.max_datagram + 1;
        let spin = core.cfg.spin_margin.as_secs_f64();
        let linger = core.cfg.linger.as_secs_f64();
        let warm_lead = core.cfg.warm_lead.as_secs_f64();
        let warmer = if warm_lead > 0.0 {
            Some(PathWarmer::new()?)
        } else {
            None
        };
        let dp = Self {
            core,
            listen,
            ep,
            timer,
            bell: bell.clone(),
            rb: RecvBatch::with_slot(BATCH, slot),
            sb: SendBatch::with_slot(BATCH, slot),
            due: Vec::with_capacity(BATCH),
            evicted: Vec::new(),
            created: Vec::new(),
            spin,
            linger,
            linger_until: f64::NEG_INFINITY,
            warmer,
            warm_lead,
            warmed_for: f64::NAN,
            last_sent: f64::NEG_INFINITY,
            armed_for: None,
            last_evict: Instant::now(),
        };
        Ok((dp, bell))
    }

    /// Run until the doorbell rings; returns the core (for the report) or a fatal error.
    pub fn run(mut self) -> io::Result<Core> {
        let mut ready = Vec::with_capacity(256);
        loop {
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
                        self.core.warm_ups = self.warmer.as_ref().map_or(0, |w| w.sent());
                        return Ok(self.core);
                    }
                    t => self.drain(Source::Flow(t - FLOW0)),
                }
            }
            self.release_due();
            if self.last_evict.elapsed() >= Duration::from_secs(1) {
                self.last_evict = Instant::now();
                let ev = self.core.flows.evict_idle(self.last_evict);
                self.core.forget(&ev);
                self.evicted.extend(ev);
                self.unregister_evicted();
            }
        }
    }

    /// The `epoll_wait` timeout (ms) for this iteration, arming the timer if needed.
    fn plan_wait(&mut self) -> io::Result<i32> {
        if self.core.now() < self.linger_until {
            return Ok(0);
        }
        let Some(next) = self.core.link.poll_timeout() else {
            self.timer.disarm()?;
            self.armed_for = None;
            return Ok(1000);
        };
        let now = self.core.now();
        // Onto a path idle for over shell::warm::IDLE, the thread wakes `warm_lead` earlier, warms
        // the path once (that send itself meets the cold path) and spins from there.
        let idle = self.warmer.is_some() && now - self.last_sent > shell::warm::IDLE.as_secs_f64();
        let wake = next - self.spin - if idle { self.warm_lead } else { 0.0 };
        // Only ahead of the spin window: a datagram already due is sent, not delayed by it.
        if idle && wake <= now && next - now > self.spin && self.warmed_for != next {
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
            Source::Flow(id) => match self.core.flows.by_id_mut(id) {
                Some(f) => f.upstream.as_raw_fd(),
                None => return,
            },
        };
        for _ in 0..MAX_BATCHES {
            match self.rb.recv(fd) {
                Ok(n) => {
                    let (now, t_now, rt) = receipt(self.core.epoch);
                    for d in self.rb.iter() {
                        let t = arrival(t_now, rt, d.stamp_ns);
                        match src {
                            Source::Listen => {
                                let Some(from) = d.from else { continue };
                                self.core.on_up(
                                    t,
                                    now,
                                    from,
                                    d.bytes,
                                    d.truncated,
                                    &mut self.evicted,
                                    &mut self.created,
                                );
                            }
                            Source::Flow(id) => self.core.on_down(t, now, id, d.bytes, d.truncated),
                        }
                    }
                    if src == Source::Listen {
                        self.register_new();
                        self.unregister_evicted();
                    } else if n > 0 {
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

    fn register_new(&mut self) {
        for nf in self.created.drain(..) {
            if let Err(e) = mmsg::enable_timestamps(nf.socket.as_raw_fd()) {
                tracing::debug!("flow {}: no kernel arrival stamps ({e})", nf.id);
            }
            if let Err(e) = self.ep.add(nf.socket.as_raw_fd(), FLOW0 + nf.id) {
                tracing::warn!("flow {}: cannot watch its upstream socket: {e}", nf.id);
            }
        }
    }

    /// Unregister evicted flows' sockets while they are still open (their descriptor
    /// numbers must not be reused by a new flow first), then drop them.
    fn unregister_evicted(&mut self) {
        for f in self.evicted.drain(..) {
            let _ = self.ep.delete(f.upstream.as_raw_fd());
        }
    }

    /// Send everything due now, batched per destination socket.
    fn release_due(&mut self) {
        let now = self.core.now();
        while let Some(r) = self.core.link.poll_release(now) {
            self.due.push(r);
        }
        if self.due.is_empty() {
            return;
        }
        let listen = self.listen.as_raw_fd();
        let due = std::mem::take(&mut self.due);
        let mut i = 0;
        while i < due.len() {
            // One run: consecutive datagrams through the same socket, at most one batch.
            let fd = fd_of(listen, &due[i].payload);
            let mut run = 0;
            for r in due[i..]
                .iter()
                .take_while(|r| fd_of(listen, &r.payload) == fd)
            {
                let p = &r.payload;
                let queued = match p.target {
                    Target::Client(a) => self.sb.push(&p.payload, a),
                    Target::Upstream(_) => self.sb.push_connected(&p.payload),
                };
                if !queued {
                    break;
                }
                run += 1;
            }
            let part = &due[i..i + run.max(1)];
            if run == 0 {
                // Cannot happen (payloads are at most the slot size); count it, go on.
                self.core
                    .sent(part[0].dir, part[0].at, self.core.now(), false);
                i += 1;
                continue;
            }
            let sent_at = self.core.now();
            self.last_sent = sent_at;
            let core = &mut self.core;
            self.sb.send_all(fd, |k, res| {
                if let Err(e) = &res {
                    tracing::debug!("send {} failed: {e}", part[k].dir);
                }
                core.sent(part[k].dir, part[k].at, sent_at, res.is_ok());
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
