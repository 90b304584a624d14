//! `controller`: the QC path tracker behind the Gain Scheduler Middleware, serving any number
//! of plants over one UDP socket. [`run`] drives the I/O-free
//! [`common::controller_core::ControllerCore`] with the wall clock.
//!
//! One OS thread owns the socket (like `netem-proxy`'s datapath): it sleeps in a blocking
//! `recvmmsg(MSG_WAITFORONE)` ([`shell::mmsg::RecvBatch::recv_wait`]), so an arriving
//! datagram wakes it directly, with no `epoll` round and no async runtime between the
//! kernel and the core; it takes up to [`BATCH`] queued datagrams per call and hands them
//! to the core in order, and for [`POLL_WINDOW`] after a batch it polls the socket
//! (`MSG_DONTWAIT`) instead of sleeping, so the next datagram of a busy fleet is taken
//! without a wake-up; replies go out with one `sendmmsg` per [`SEND_EVERY`] datagrams
//! (one: each reply at once). Asked to ([`ServeOptions::realtime`], `--realtime`), the
//! thread runs `SCHED_FIFO` ([`shell::sched::CONTROLLER_PRIORITY`]), so a datagram's
//! wake-up does not wait for an ordinary process's time slice; it then polls only while its
//! CPU time stays clear of the kernel's real-time allowance ([`shell::rt_budget`]), which
//! would otherwise stop it for the rest of a second. The async caller only waits
//! for shutdown; the thread sees it within [`MAX_WAIT`].
//!
//! Figures in the [`ControllerReport`]: `arrival_to_send`, from the kernel's arrival stamp
//! (`SO_TIMESTAMPNS`) of a datagram to the `sendmmsg` that handed its reply to the kernel
//! (the controller's whole share of a loop: time in the socket buffer, the wake-up, the
//! datagrams ahead of it in the batch, the core and the send); and two of its components:
//! `wake`, from the arrival stamp to the core taking the datagram out of its batch, and
//! `handling`, from the core taking it to the `sendmmsg`.

pub mod fault;

use common::controller_core::{ControllerConfig, ControllerCore, ControllerCounters, Decision};
use common::reservoir::Reservoir;
use common::stats::Summary;
use recording::{Recorder, TimeBase};
use shell::mmsg::{self, RecvBatch, SendBatch};
use shell::rt_budget::{self, RtBudget};
use shell::Clock;
use std::future::Future;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Timings kept for the report's quantiles, per figure (as the plant keeps its RTTs,
/// `common::plant_core::RTT_SAMPLE_KEPT`).
pub const TIMING_KEPT: usize = 20_000;

/// What the controller reports when it stops.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ControllerReport {
    pub counters: ControllerCounters,
    pub sessions_at_end: usize,
    /// Time from the core taking a datagram out of its batch to its reply handed to the
    /// socket (s): a component of `arrival_to_send`, without the time in the socket buffer
    /// or behind earlier datagrams of the batch.
    pub handling: Summary,
    /// Time from the kernel's arrival stamp of a datagram to its reply handed to the socket
    /// (`sendmmsg` returned) (s): what the controller adds to a loop (empty where the kernel
    /// gives no stamps).
    pub arrival_to_send: Summary,
    /// Time from the kernel's arrival stamp to the core taking the datagram (s): the
    /// controller's wake-up (empty where the kernel gives no stamps).
    pub wake: Summary,
    pub send_errors: u64,
    /// Failed receives (e.g. ICMP errors reported on the socket), skipped.
    pub recv_errors: u64,
    /// The I/O thread ran `SCHED_FIFO`.
    pub realtime: bool,
    /// Bytes the keep-warm thread sent through its private socket
    /// ([`ServeOptions::keep_warm`]).
    pub warm_ups: u64,
    /// The middleware's prediction errors (m) at the instant each command landed
    /// (`common::controller_core::Decision::prediction_error`); empty when it does not
    /// predict.
    pub prediction_error: Summary,
}

/// How the controller serves, besides its configuration.
#[derive(Clone, Default)]
pub struct ServeOptions {
    /// Authenticate every packet with this key (replies of new sessions are then numbered
    /// from the wall-clock time in ns, so a restarted controller's replies pass the plants'
    /// replay windows).
    pub key: Option<Arc<proto::auth::Key>>,
    /// Ask for `SCHED_FIFO` for the I/O thread (best effort).
    pub realtime: bool,
    /// Keep the kernel's UDP path warm while idle: a thread sends one byte through a
    /// private loopback socket every [`shell::warm::IDLE`] without traffic
    /// ([`shell::warm::KeepWarm`]; the binary's default, `--no-keep-warm` turns it off).
    pub keep_warm: bool,
    /// Record every session's decisions and datagrams (`--mcap`, `--live`;
    /// docs/RECORDING.md).
    pub record: Option<RecordTo>,
    /// A documented flaw for the conformance tester's mutation matrix ([`fault`]).
    pub fault: Option<fault::Fault>,
}

/// Where the controller records (a file, a live view, or both) and the scenario to keep.
#[derive(Debug, Clone)]
pub struct RecordTo {
    pub file: Option<std::path::PathBuf>,
    pub live: Option<SocketAddr>,
    /// Origins the live view accepts besides loopback ones (`--live-origin`).
    pub live_origins: Vec<String>,
    pub scenario_toml: String,
}

/// Receive buffer asked for (the kernel caps it at `net.core.rmem_max`): room for a burst
/// of thousands of sensor packets when a whole fleet's ticks fire together.
const RCVBUF_BYTES: libc::c_int = 8 << 20;

/// Datagrams handled per wake-up (one `recvmmsg`) before the loop looks at shutdown and
/// timers again: at ~1.5 us each, a full batch adds under 50 us.
pub const BATCH: usize = 32;

/// Replies sent together (one `sendmmsg`). 1: each reply leaves as soon as it is
/// computed. Measured with `bench loadgen`: groups of 8 raised the handling p99 from
/// 20-50 us to ~1 ms (a host stall during a group delays all of it) for no gain
/// in throughput; the receive side's batching is what helps (no loss at N = 4000).
pub const SEND_EVERY: usize = 1;

/// After a batch, the thread polls the socket without sleeping for this long before it
/// waits in the kernel again: a datagram arriving within it is taken without a wake-up.
pub const POLL_WINDOW: Duration = Duration::from_micros(20);

/// Longest sleep in the kernel before the thread looks at shutdown and the core's timers
/// (session eviction, whose deadlines are seconds away) again.
pub const MAX_WAIT: Duration = Duration::from_millis(20);

/// Longest wait for room in the socket's send buffer before the queued replies count as
/// send errors.
const SEND_WAIT_MS: i32 = 100;

/// Serve until `shutdown` resolves.
pub async fn run_with(
    socket: tokio::net::UdpSocket,
    cfg: ControllerConfig,
    opts: ServeOptions,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ControllerReport> {
    let socket = socket.into_std()?;
    socket.set_nonblocking(false)?;
    let stop = Arc::new(AtomicBool::new(false));
    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    let flag = stop.clone();
    std::thread::Builder::new()
        .name("controller-io".into())
        .spawn(move || {
            let _ = done_tx.send(serve(socket, cfg, opts, &flag));
        })?;
    tokio::pin!(done_rx);
    tokio::select! {
        r = &mut done_rx => return r?,
        _ = shutdown => stop.store(true, Ordering::Relaxed),
    }
    done_rx.await?
}

/// The I/O thread: blocking receive, the core, replies; until `stop` is set.
fn serve(
    socket: UdpSocket,
    cfg: ControllerConfig,
    opts: ServeOptions,
    stop: &AtomicBool,
) -> anyhow::Result<ControllerReport> {
    let fd = socket.as_raw_fd();
    let realtime = prepare_thread(fd, opts.realtime)?;
    let clock = Clock::start();
    let rec = start_recording(opts.record.as_ref(), &clock, opts.key.clone())?;
    let core = new_core(cfg, opts.key.clone());
    let traffic = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let keep_warm = if opts.keep_warm {
        shell::warm::KeepWarm::spawn(shell::warm::IDLE, traffic.clone())
            .map_err(|e| tracing::info!("no keep-warm thread: {e}"))
            .ok()
    } else {
        None
    };
    let mut server = Server::new(fd, clock, core, rec, &opts, traffic);
    if realtime {
        server.budget = RtBudget::new(RtBudget::kernel_allowance());
    }
    let mut rx = RecvBatch::new(BATCH);
    while !stop.load(Ordering::Relaxed) {
        let n = server.receive(&mut rx);
        server.handle_batch(&rx, n);
        server.check_timers();
    }
    Ok(server.finish(realtime, keep_warm.map_or(0, |k| k.stop())))
}

/// The I/O thread's scheduling and its socket's options; whether it runs `SCHED_FIFO`.
fn prepare_thread(fd: RawFd, want_realtime: bool) -> anyhow::Result<bool> {
    let realtime =
        want_realtime && shell::sched::try_set_realtime(shell::sched::CONTROLLER_PRIORITY);
    if want_realtime && !realtime {
        tracing::info!("SCHED_FIFO refused: serving as an ordinary thread");
    }
    mmsg::set_rcvbuf(fd, RCVBUF_BYTES);
    mmsg::set_recv_timeout(fd, MAX_WAIT)?;
    if let Err(e) = mmsg::enable_timestamps(fd) {
        tracing::debug!("SO_TIMESTAMPNS refused ({e}): no wake-up figures");
    }
    Ok(realtime)
}

/// The recorder `to` asks for (a file, a live view, or both), on `clock`'s time base.
fn start_recording(
    to: Option<&RecordTo>,
    clock: &Clock,
    key: Option<Arc<proto::auth::Key>>,
) -> anyhow::Result<Option<Recorder>> {
    let Some(to) = to else {
        return Ok(None);
    };
    let (t, rt) = clock.receipt();
    if let Some(a) = to.live.filter(|a| !a.ip().is_loopback()) {
        tracing::warn!(
            addr = %a,
            "live view on a non-loopback address: anyone who reaches it reads the telemetry (it has no authentication; a browser page is refused unless its Origin is loopback or given by --live-origin); docs/RECORDING.md"
        );
    }
    let origins = recording::live_gate::Origins {
        allowed: to.live_origins.clone(),
    };
    let live = to
        .live
        .map(|a| recording::live::Live::start(a, origins))
        .transpose()?;
    if let Some(l) = &live {
        tracing::info!(addr = %l.addr(), "live view (Foxglove WebSocket)");
    }
    let base = TimeBase::realtime(t, rt);
    let mut r = Recorder::new(to.file.as_deref(), live, base, key)?;
    r.scenario(&to.scenario_toml)?;
    Ok(Some(r))
}

/// The core of `cfg`, its sources by IP address, and with `key` its cookies, key and reply
/// numbering.
fn new_core(
    cfg: ControllerConfig,
    key: Option<Arc<proto::auth::Key>>,
) -> ControllerCore<SocketAddr> {
    let mut core: ControllerCore<SocketAddr> = ControllerCore::new(cfg);
    core.set_source_of(common::controller_core::source_of_socket);
    if let Some(k) = key {
        // A fresh secret per process: a restarted controller honours no earlier cookie.
        core.set_cookie_secret(proto::cookie::CookieSecret::new(rand::random()));
        core.set_key(k);
        let ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        core.set_seq_base(ns);
    }
    core
}

/// Exact moments, quantiles from a bounded sample: memory stays flat on long runs (the
/// three hold 480 kB at most, reached after 20,000 datagrams).
struct Timings {
    handling: Reservoir,
    wake: Reservoir,
    arrival_to_send: Reservoir,
}

/// The I/O thread's state between two receives.
struct Server {
    fd: RawFd,
    clock: Clock,
    core: ControllerCore<SocketAddr>,
    rec: Option<Recorder>,
    key: Option<Arc<proto::auth::Key>>,
    fault: Option<fault::Fault>,
    /// Datagrams received, for the keep-warm thread.
    traffic: Arc<std::sync::atomic::AtomicU64>,
    tx: SendBatch,
    timings: Timings,
    send_errors: u64,
    recv_errors: u64,
    /// The datagrams whose replies wait for the next flush: taken at, kernel stamp.
    group: Vec<(Instant, Option<i128>)>,
    /// The core's timers (a scan over the sessions) are looked at once per MAX_WAIT.
    next_timer_check: f64,
    /// One drop reason taking every sample (a key that differs) is warned about once.
    dominance: proto::drops::Dominance,
    /// Until when the socket is polled rather than waited on (a batch came just before).
    poll_until: Option<Instant>,
    /// Whether the thread may poll: not near the kernel's real-time allowance (a
    /// `SCHED_FIFO` thread, `--realtime`).
    budget: RtBudget,
}

impl Server {
    fn new(
        fd: RawFd,
        clock: Clock,
        core: ControllerCore<SocketAddr>,
        rec: Option<Recorder>,
        opts: &ServeOptions,
        traffic: Arc<std::sync::atomic::AtomicU64>,
    ) -> Self {
        Self {
            fd,
            clock,
            core,
            rec,
            key: opts.key.clone(),
            fault: opts.fault,
            traffic,
            tx: SendBatch::new(BATCH),
            timings: Timings {
                handling: Reservoir::new(TIMING_KEPT),
                wake: Reservoir::new(TIMING_KEPT),
                arrival_to_send: Reservoir::new(TIMING_KEPT),
            },
            send_errors: 0,
            recv_errors: 0,
            group: Vec::with_capacity(SEND_EVERY),
            next_timer_check: 0.0,
            dominance: proto::drops::Dominance::new(),
            poll_until: None,
            budget: RtBudget::new(None),
        }
    }

    /// Take what the socket holds into `rx`: polled within [`POLL_WINDOW`] of the last
    /// batch, else waited for (at most [`MAX_WAIT`]). The number of datagrams taken.
    fn receive(&mut self, rx: &mut RecvBatch) -> usize {
        rt_budget::sample(&mut self.budget, || self.clock.now());
        let polling =
            self.budget.poll_spin() && self.poll_until.is_some_and(|t| Instant::now() < t);
        let got = match polling {
            true => rx.recv(self.fd),
            false => rx.recv_wait(self.fd),
        };
        let n = match got {
            Ok(n) => n,
            Err(e) => {
                if !matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) {
                    // ICMP errors reported on the socket and the like: skipped.
                    self.recv_errors += 1;
                }
                0
            }
        };
        if n > 0 {
            self.traffic.fetch_add(n as u64, Ordering::Relaxed);
            self.poll_until = Some(Instant::now() + POLL_WINDOW);
        }
        n
    }

    /// The first `n` datagrams of `rx`, in order, each to the core and its replies out.
    fn handle_batch(&mut self, rx: &RecvBatch, n: usize) {
        // The batch's receipt on both clocks: each sample's arrival (`ctrl_recv_ns`) is its
        // kernel stamp on the controller's clock.
        let receipt = self.clock.receipt();
        for j in 0..n {
            self.handle_one(rx.get(j), receipt);
            if self.group.len() == SEND_EVERY || j + 1 == n {
                self.flush_group();
            }
        }
    }

    /// One datagram to the core; its decision, if it got one, billed and recorded; the
    /// replies queued.
    fn handle_one(&mut self, d: mmsg::Received<'_>, (t_rx, rt_rx): (f64, i128)) {
        let taken = Instant::now();
        self.group.push((taken, d.stamp_ns));
        if let Some(age) = mmsg::stamp_age(d.stamp_ns, mmsg::realtime_ns()) {
            self.timings.wake.push(age);
        }
        let now = self.clock.now();
        let Some(from) = d.from else {
            self.recv_errors += 1;
            return self.send_replies();
        };
        let arrived = shell::clock::arrival(t_rx, rt_rx, d.stamp_ns);
        let key = self.key.as_deref();
        let faulty = self.fault.and_then(|f| f.incoming(key, from, d.bytes));
        let bytes = faulty.as_deref().unwrap_or(d.bytes);
        self.core
            .handle_datagram(arrived.min(self.clock.now()), from, bytes);
        let decision = self.core.poll_decision();
        if decision.is_some() {
            // The core's time on this sample, billed to its session's budget.
            self.core.charge(taken.elapsed().as_secs_f64());
        }
        // Only a datagram of a session that exists gets recorded (and a channel).
        if self.core.last_in_session() {
            keep_recording(&mut self.rec, |r| record(r, now, d.bytes, decision));
        }
        self.send_replies();
        // Only when someone listens: nothing per datagram otherwise.
        if let Some(d) = decision.filter(|_| tracing::enabled!(tracing::Level::TRACE)) {
            tracing::trace!(
                plant = d.plant_id,
                seq = d.sample_seq,
                tau_hat = d.tau_hat,
                v = d.cmd.v,
                omega = d.cmd.omega,
                "decision"
            );
        }
    }

    /// Every reply the core has queued, stamped as it is handed to the socket (its
    /// `ctrl_send_ns` and `send_time_ns`), recorded, and queued for the next `sendmmsg`.
    fn send_replies(&mut self) {
        let key = self.key.clone();
        while let Some((to, mut pkt)) = self.core.poll_transmit() {
            let sent_s = self.clock.now();
            let sent_ns = common::plant_core::secs_to_ns(sent_s);
            proto::auth::stamp_send(key.as_deref(), &mut pkt, sent_ns);
            let again = self.fault.and_then(|f| f.apply(key.as_deref(), &mut pkt));
            keep_recording(&mut self.rec, |r| r.sent(sent_s, &pkt, true));
            for p in std::iter::once(&pkt).chain(&again) {
                if self.tx.is_full() {
                    self.send_errors += flush(self.fd, &mut self.tx);
                }
                if !self.tx.push(p, to) {
                    self.send_errors += 1;
                }
            }
        }
    }

    /// Send the queued replies; time each datagram of the group to this send.
    fn flush_group(&mut self) {
        self.send_errors += flush(self.fd, &mut self.tx);
        let sent = Instant::now();
        let sent_rt = mmsg::realtime_ns();
        for (t_in, stamp) in self.group.drain(..) {
            self.timings.handling.push((sent - t_in).as_secs_f64());
            if let Some(age) = mmsg::stamp_age(stamp, sent_rt) {
                self.timings.arrival_to_send.push(age);
            }
        }
    }

    /// The core's timers (idle sessions), and the dominant drop reason, once per
    /// [`MAX_WAIT`].
    fn check_timers(&mut self) {
        let now = self.clock.now();
        if now >= self.next_timer_check {
            self.next_timer_check = now + MAX_WAIT.as_secs_f64();
            if self.core.poll_timeout().is_some_and(|d| d <= now) {
                self.core.handle_timeout(now);
            }
            self.warn_dominant();
        }
    }

    fn warn_dominant(&mut self) {
        let c = self.core.counters();
        let accepted = c.received.saturating_sub(c.drops.total());
        if let Some(line) = self.dominance.check(&c.drops, accepted) {
            tracing::warn!("controller: {line}");
        }
    }

    /// Close the recording; the report.
    fn finish(mut self, realtime: bool, warm_ups: u64) -> ControllerReport {
        self.warn_dominant();
        match self.rec.take().map(Recorder::finish) {
            Some(Ok(w)) => tracing::info!(messages = w.total, bytes = w.bytes, "recording written"),
            Some(Err(e)) => tracing::warn!("recording incomplete: {e}"),
            None => {}
        }
        ControllerReport {
            counters: self.core.counters().clone(),
            sessions_at_end: self.core.sessions(),
            handling: self.timings.handling.summary(),
            wake: self.timings.wake.summary(),
            arrival_to_send: self.timings.arrival_to_send.summary(),
            send_errors: self.send_errors,
            recv_errors: self.recv_errors,
            realtime,
            warm_ups,
            prediction_error: self.core.prediction_errors().summary(),
        }
    }
}

/// Record with `f`; on its first error, warn and stop recording (the controller keeps
/// serving).
fn keep_recording(
    rec: &mut Option<Recorder>,
    f: impl FnOnce(&mut Recorder) -> Result<(), recording::RecordError>,
) {
    if let Some(r) = rec.as_mut() {
        if let Err(e) = f(r) {
            tracing::warn!("recording stopped: {e}");
            *rec = None;
        }
    }
}

/// Record one datagram received at `now` and, if it was decided on, the decision.
fn record(
    r: &mut Recorder,
    now: f64,
    bytes: &[u8],
    decision: Option<Decision>,
) -> Result<(), recording::RecordError> {
    r.received(now, bytes)?;
    match decision {
        Some(d) => r.decision(now, &d),
        None => Ok(()),
    }
}

/// Send everything queued in `tx`, waiting (bounded) for room in the socket's buffer.
/// Returns the number of datagrams that could not be sent.
fn flush(fd: RawFd, tx: &mut SendBatch) -> u64 {
    let mut errors = 0;
    while tx.pending() > 0 {
        match tx.send(fd) {
            Ok(_) => {}
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                if !mmsg::wait_writable(fd, SEND_WAIT_MS) {
                    errors += tx.pending() as u64;
                    *tx = SendBatch::new(BATCH);
                }
            }
            // The first unsent datagram failed (and was dropped from the queue).
            Err(_) => errors += 1,
        }
    }
    errors
}

#[cfg(test)]
mod tests {
    use super::*;
    use ispace_integration::fixtures::{controller_config, encoded, sensor_at_rest};
    use proto::wire::{self, Packet};

    fn sensor(seq: u64) -> Vec<u8> {
        encoded(&Packet::Sensor(sensor_at_rest(7, 1, seq)))
    }

    /// Serve with `opts` while `client` (blocking, so off the runtime that polls the
    /// server) talks to the controller's address; then shut down and return the report.
    fn serve_while(
        opts: ServeOptions,
        client: impl FnOnce(std::net::SocketAddr, &std::net::UdpSocket) + Send + 'static,
    ) -> ControllerReport {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let socket = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            let addr = socket.local_addr().unwrap();
            let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
            let server = tokio::spawn(run_with(
                socket,
                controller_config("turn90", 4).unwrap(),
                opts,
                async {
                    let _ = stop_rx.await;
                },
            ));
            tokio::task::spawn_blocking(move || {
                let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
                sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
                client(addr, &sock)
            })
            .await
            .unwrap();
            stop_tx.send(()).unwrap();
            server.await.unwrap().unwrap()
        })
    }

    #[test]
    fn an_idle_controller_keeps_its_path_warm_only_when_asked() {
        for keep_warm in [true, false] {
            let opts = ServeOptions {
                keep_warm,
                ..ServeOptions::default()
            };
            let report = serve_while(opts, |addr, client| {
                // One answered sample: the I/O thread is serving. Then 300 ms without
                // traffic, the thing under test.
                client.send_to(&sensor(1), addr).unwrap();
                let mut buf = [0u8; 512];
                client.recv(&mut buf).expect("a reply");
                std::thread::sleep(Duration::from_millis(300));
            });
            if keep_warm {
                // The wiring, not the rate (the thread's own test observes its warm-ups;
                // the rate is `bench`'s): one warm-up needs two looks of the 1 ms thread in
                // 300 ms, missed only by a stall of the thread that long, beyond this
                // VM's documented 27-55 ms. Measured here: 270-291 in 300 ms (11 runs).
                assert!(
                    report.warm_ups >= 1,
                    "{} warm-ups in 300 ms idle",
                    report.warm_ups
                );
                eprintln!("{} warm-ups in 300 ms idle", report.warm_ups);
            } else {
                assert_eq!(report.warm_ups, 0);
            }
        }
    }

    /// The I/O thread answers samples, counts garbage, measures its wake-up from the
    /// kernel's stamps, and stops when the caller's shutdown resolves.
    #[test]
    fn serves_counts_and_stops_on_shutdown() {
        let report = serve_while(ServeOptions::default(), |addr, client| {
            client.send_to(b"not a packet", addr).unwrap();
            let mut buf = [0u8; 512];
            let mut busy = 0;
            for seq in 1..=3 {
                client.send_to(&sensor(seq), addr).unwrap();
                let n = client.recv(&mut buf).expect("a reply to every sample");
                match wire::decode(&buf[..n]) {
                    Ok(Packet::Control(c)) => {
                        assert_eq!(c.echo_sample_seq, seq);
                        // t3 is stamped as the reply leaves, after t2 (docs/PROTOCOL.md §13).
                        assert_eq!(c.header.send_time_ns, c.ctrl_send_ns);
                        busy += usize::from(c.ctrl_send_ns > c.ctrl_recv_ns);
                    }
                    other => panic!("expected a control packet, got {other:?}"),
                }
            }
            assert!(busy >= 2, "t3 - t2 > 0 in only {busy} of 3 replies");
        });
        assert_eq!(report.counters.received, 4);
        assert_eq!(report.counters.replies, 3);
        assert_eq!(report.counters.drops.total(), 1);
        assert_eq!(
            report.handling.count, 4,
            "every datagram the core took is timed"
        );
        assert_eq!(
            report.wake.count, 4,
            "every datagram carried a kernel stamp"
        );
        assert!(report.wake.min >= 0.0);
        assert_eq!(
            report.arrival_to_send.count, 4,
            "every stamped datagram is timed to its reply's send"
        );
        // Each datagram's arrival-to-send contains its wake-up (read earlier on the same
        // clock).
        assert!(report.arrival_to_send.max >= report.wake.max);
        assert!(report.arrival_to_send.mean >= report.wake.mean);
        assert!(!report.realtime);
    }
}
