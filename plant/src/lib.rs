//! `plant`: the UGV in real time behind a UDP socket. [`run_timed`] drives the I/O-free
//! [`common::plant_core::PlantCore`] with the wall clock: every datagram from the controller
//! is handed to the core the instant it arrives, sampling ticks fire on the timer, and the
//! ground truth is written as CSV.
//!
//! Sampling instants ([`TimerMode::Precise`], the default): a `timerfd` ([`timer`]) wakes
//! the runtime `spin` before the tick, then the loop busy-waits to the exact instant while
//! still serving the socket (so a command arriving meanwhile takes effect at once). With
//! [`TimerMode::Tokio`] (the baseline, and the fleet's load generator) ticks use tokio's
//! 1 ms timer wheel. [`run_timed`] also returns what was achieved: how late each tick
//! fired, how long each applied command waited between the kernel's arrival timestamp
//! ([`stamped`]) and taking effect, and the RTTs measured, in order.

pub mod fault;
pub mod fleet;
pub mod record;
pub mod report;
pub mod ros2_robot;
pub mod stamped;
pub mod timer;

use common::path::Path;
use common::plant_core::{
    PlantConfig, PlantCore, PlantSession, PlantSummary, Robot, TrajectoryRow,
};
use common::ugv::UgvParams;
use shell::Clock;
use std::future::Future;
use std::io::Write;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio::io::Interest;
use tokio::net::UdpSocket;

/// How sampling ticks are timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimerMode {
    /// tokio's timer wheel (1 ms granularity).
    Tokio,
    /// A timerfd armed `spin` before the tick, then a busy wait to the instant.
    Precise { spin: Duration },
}

impl Default for TimerMode {
    fn default() -> Self {
        TimerMode::Precise { spin: DEFAULT_SPIN }
    }
}

/// Default spin margin of [`TimerMode::Precise`]: above the usual timerfd wake-up latency
/// measured here (tens of us), small enough to cost ~2 % of a core at T = 10 ms.
pub const DEFAULT_SPIN: Duration = Duration::from_micros(200);

/// Most timing samples kept (about 3 hours of ticks at 10 ms).
const MAX_TIMING_SAMPLES: usize = 1 << 20;

/// Most RTTs kept in order in [`PlantTiming::rtts`] (512 kB; the summary's statistics
/// cover every RTT without them).
pub const RTT_LOG_MAX: usize = 1 << 16;

/// What the run achieved in real time (seconds).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct PlantTiming {
    pub timer: String,
    pub ticks: u64,
    /// Actual minus scheduled instant of each sampling tick.
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub tick_late_p50_s: f64,
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub tick_late_p99_s: f64,
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub tick_late_max_s: f64,
    /// Commands applied that carried a kernel arrival timestamp.
    pub cmd_stamped: u64,
    /// From the kernel's arrival timestamp to the command taking effect.
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub cmd_latency_p50_s: f64,
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub cmd_latency_p99_s: f64,
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub cmd_latency_max_s: f64,
    /// From a sample's instant (the clock reading its pose and RTT start from) to its
    /// sensor packet handed to the kernel: the plant's own share of every RTT.
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub sample_to_send_p50_s: f64,
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub sample_to_send_p99_s: f64,
    /// Raw tick lateness samples, for the caller's own statistics (not serialised).
    #[serde(skip)]
    pub tick_late: Vec<f64>,
    #[serde(skip)]
    pub cmd_latency: Vec<f64>,
    #[serde(skip)]
    pub sample_to_send: Vec<f64>,
    /// The first [`RTT_LOG_MAX`] RTTs the plant measured, in order (not serialised), for
    /// timing benchmarks that pair them with the proxy's delays.
    #[serde(skip)]
    pub rtts: Vec<f64>,
    /// What `--mcap` recorded (not serialised here).
    #[serde(skip)]
    pub recording: Option<recording::RecordSummary>,
}

impl PlantTiming {
    fn finish(mut self) -> Self {
        let t = common::stats::summarize(&self.tick_late);
        let c = common::stats::summarize(&self.cmd_latency);
        self.ticks = t.count as u64;
        self.tick_late_p50_s = t.p50;
        self.tick_late_p99_s = t.p99;
        self.tick_late_max_s = t.max;
        self.cmd_stamped = c.count as u64;
        self.cmd_latency_p50_s = c.p50;
        self.cmd_latency_p99_s = c.p99;
        self.cmd_latency_max_s = c.max;
        let s = common::stats::summarize(&self.sample_to_send);
        self.sample_to_send_p50_s = s.p50;
        self.sample_to_send_p99_s = s.p99;
        self
    }
}

fn keep(v: &mut Vec<f64>, x: f64) {
    keep_at_most(v, x, MAX_TIMING_SAMPLES);
}

/// Append `x` to `v` unless it holds `max` values already.
pub(crate) fn keep_at_most(v: &mut Vec<f64>, x: f64, max: usize) {
    if v.len() < max {
        v.push(x);
    }
}

/// CPU time (user + system) used by this process so far (s).
pub fn process_cpu_s() -> f64 {
    // SAFETY: getrusage writes into the struct we own.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

/// Everything a plant run needs besides its socket.
pub struct PlantRun {
    pub core: PlantConfig,
    pub robot: UgvParams,
    pub path: Path,
    /// Where sensor packets go (the proxy or the controller); replies from elsewhere are
    /// dropped as `wrong_source`.
    pub controller: SocketAddr,
    /// Ground-truth CSV sink.
    pub csv: Option<Box<dyn Write + Send>>,
    /// Print a `progress {json}` line on stdout every this many seconds.
    pub progress_every: Option<f64>,
    /// How sampling ticks are timed.
    pub timer: TimerMode,
    /// Before a tick that sends a sample, warm this CPU's UDP path ([`shell::warm`]) if
    /// this thread has not within [`shell::warm::IDLE`].
    pub warm_up: bool,
    /// Record the run (`--mcap`).
    pub mcap: Option<record::McapOut>,
}

thread_local! {
    /// This thread's private loopback socket (one per fleet worker thread).
    static WARMER: std::cell::RefCell<Option<shell::warm::PathWarmer>> =
        const { std::cell::RefCell::new(None) };
}

/// Warm this thread's UDP path unless it did within [`shell::warm::IDLE`].
fn warm_path() {
    WARMER.with(|w| {
        let mut w = w.borrow_mut();
        if w.is_none() {
            *w = shell::warm::PathWarmer::new().ok();
        }
        if let Some(p) = w.as_mut() {
            p.warm_if_idle();
        }
    });
}

/// Run until the robot arrives, `max_time` passes or `shutdown` resolves, and return the
/// summary and the real-time figures achieved. The robot is always stopped at the end.
pub async fn run_timed(
    socket: UdpSocket,
    run: PlantRun,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<(PlantSummary, PlantTiming)> {
    let clock = Clock::start();
    let core = PlantCore::new(run.core.clone(), run.robot.clone(), run.path.clone());
    let (core, timing) = run_session(socket, run, core, clock, shutdown).await?;
    Ok((core.summary(), timing))
}

/// [`run_timed`] over any robot: drive `core` on `clock` (the clock the robot dates its
/// readings on; the session's time 0 is its origin) until it finishes or `shutdown`
/// resolves, and return it (with its robot) and the real-time figures. `run.core`,
/// `run.robot` and `run.path` are not read: `core` holds them.
pub async fn run_session<R: Robot>(
    socket: UdpSocket,
    mut run: PlantRun,
    mut core: PlantSession<R>,
    clock: Clock,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<(PlantSession<R>, PlantTiming)> {
    let mut rec = match run.mcap.take() {
        Some(out) => Some(record::PlantRecorder::start(&out, &run, &clock)?),
        None => None,
    };
    write_csv_header(&mut run.csv, core.robot().pose_source())?;
    let (timer, spin, mut timing) = timer_of(run.timer)?;
    if let Err(e) = stamped::enable_timestamps(&socket) {
        tracing::debug!("SO_TIMESTAMPNS refused ({e}): no command-latency figures");
    }
    tokio::pin!(shutdown);
    let mut buf = vec![0u8; 2048];
    let mut send_errors = 0u64;
    core.handle_timeout(clock.now());
    // The instant of the last tick, until its sample (if any) has been sent.
    let mut tick_at: Option<f64> = None;
    let mut watch = Watch::default();
    loop {
        flush(
            &mut core,
            &clock,
            &socket,
            run.controller,
            &mut send_errors,
            &mut rec,
        )
        .await;
        if let Some(t) = tick_at.take() {
            keep(&mut timing.sample_to_send, clock.now() - t);
        }
        drain_rows(&mut core, &mut run.csv, &mut rec)?;
        watch.check(&clock, run.progress_every, &core);
        if core.finished().is_some() {
            break;
        }
        // While nothing is due: the robot presteps to the next tick, so that tick's sample
        // leaves without waiting for the integration.
        core.handle_idle();
        let deadline = core.poll_timeout().unwrap_or(clock.now() + 1.0);
        let at = clock.instant_at(deadline);
        let wake_at = at.checked_sub(spin).unwrap_or(at);
        tokio::select! {
            biased;
            _ = &mut shutdown => {
                core.stop(clock.now());
                break;
            }
            r = recv(&socket, &mut buf) => {
                on_datagram(&mut core, &clock, run.controller, r, &buf, &mut timing, &mut rec);
            }
            _ = sleep_until(timer.as_ref(), wake_at) => {
                // Before the sample instant: with the precise timer ~`spin` ahead of it; with
                // tokio's it only moves the (late) instant by the warm-up's few microseconds.
                if run.warm_up && core.samples_at(deadline) {
                    warm_path();
                }
                if timer.is_some() {
                    spin_to(at, &socket, &mut buf, &mut core, &clock, run.controller, &mut timing, &mut rec);
                }
                let now = clock.now();
                keep(&mut timing.tick_late, now - deadline);
                let samples = core.counters().samples;
                core.handle_timeout(now);
                if core.counters().samples > samples {
                    tick_at = Some(now);
                }
            }
        }
    }
    warn_dominant(&mut watch.dominance, &core);
    drain_rows(&mut core, &mut run.csv, &mut rec)?;
    let timing = finish_run(&core, &mut run, send_errors, timing, rec)?;
    Ok((core, timing))
}

/// What the loop prints or warns about now and then: the progress line (every
/// `progress_every` s) and one drop reason taking every reply (a key that differs; checked
/// every second, warned about once).
#[derive(Default)]
struct Watch {
    next_progress: f64,
    next_drop_check: f64,
    dominance: proto::drops::Dominance,
}

impl Watch {
    fn check<R: Robot>(
        &mut self,
        clock: &Clock,
        progress_every: Option<f64>,
        core: &PlantSession<R>,
    ) {
        if let Some(every) = progress_every {
            let now = clock.now();
            if now >= self.next_progress {
                self.next_progress = now + every;
                print_progress(core);
            }
        }
        if clock.now() >= self.next_drop_check {
            self.next_drop_check = clock.now() + 1.0;
            warn_dominant(&mut self.dominance, core);
        }
    }
}

/// Busy-wait to the tick `at`, applying any command that arrives meanwhile.
#[allow(clippy::too_many_arguments)]
fn spin_to<R: Robot>(
    at: Instant,
    socket: &UdpSocket,
    buf: &mut [u8],
    core: &mut PlantSession<R>,
    clock: &Clock,
    controller: SocketAddr,
    timing: &mut PlantTiming,
    rec: &mut Option<record::PlantRecorder>,
) {
    while Instant::now() < at {
        match socket.try_io(Interest::READABLE, || stamped::recv_stamped(socket, buf)) {
            Ok(r) => on_datagram(core, clock, controller, Ok(r), buf, timing, rec),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) => on_datagram(core, clock, controller, Err(e), buf, timing, rec),
        }
    }
}

/// The ground-truth CSV's header, after a note when the pose is not ground truth but the
/// robot's `source`.
fn write_csv_header(csv: &mut Option<Box<dyn Write + Send>>, source: &str) -> anyhow::Result<()> {
    if let Some(w) = csv.as_mut() {
        if source != "ground_truth" {
            // No ground truth: say what the pose columns (and the costs) are.
            writeln!(
                w,
                "# pose from {source} (no ground truth); dist and J1 from it"
            )?;
        }
        writeln!(w, "{}", TrajectoryRow::CSV_HEADER)?;
    }
    Ok(())
}

/// The tick timer of `mode` (none: tokio's), how long before a tick to wake and spin, and
/// the timing figures naming the timer.
fn timer_of(mode: TimerMode) -> anyhow::Result<(Option<timer::TickTimer>, Duration, PlantTiming)> {
    let (timer, spin) = match mode {
        TimerMode::Tokio => (None, Duration::ZERO),
        TimerMode::Precise { spin } => (Some(timer::TickTimer::new()?), spin),
    };
    let timing = PlantTiming {
        timer: match mode {
            TimerMode::Tokio => "tokio".into(),
            TimerMode::Precise { spin } => format!("precise(spin {} us)", spin.as_micros()),
        },
        ..PlantTiming::default()
    };
    Ok((timer, spin, timing))
}

/// After the loop: flush the CSV, print the last progress line, warn of send errors, and
/// close the recording (one that failed is reported, not the run failed: the robot is
/// stopped and the run's results stand).
fn finish_run<R: Robot>(
    core: &PlantSession<R>,
    run: &mut PlantRun,
    send_errors: u64,
    timing: PlantTiming,
    rec: Option<record::PlantRecorder>,
) -> anyhow::Result<PlantTiming> {
    if let Some(w) = run.csv.as_mut() {
        w.flush()?;
    }
    if run.progress_every.is_some() {
        print_progress(core);
    }
    if send_errors > 0 {
        tracing::warn!(send_errors, "some sensor packets could not be sent");
    }
    let mut timing = timing.finish();
    match rec.map(record::PlantRecorder::finish) {
        Some(Ok(w)) => timing.recording = Some(w),
        Some(Err(e)) => tracing::warn!("recording incomplete: {e}"),
        None => {}
    }
    Ok(timing)
}

/// Warn once when one drop reason takes the replies ([`proto::drops::Dominance`]).
fn warn_dominant<R: Robot>(d: &mut proto::drops::Dominance, core: &PlantSession<R>) {
    let c = core.counters();
    if let Some(line) = d.check(&c.drops, c.commands_applied) {
        tracing::warn!("plant: {line}");
    }
}

type Received = std::io::Result<(usize, SocketAddr, Option<i128>)>;

async fn recv(socket: &UdpSocket, buf: &mut [u8]) -> Received {
    loop {
        socket.readable().await?;
        match socket.try_io(Interest::READABLE, || stamped::recv_stamped(socket, buf)) {
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
            r => return r,
        }
    }
}

async fn sleep_until(timer: Option<&timer::TickTimer>, at: Instant) {
    match timer {
        Some(t) => {
            if t.sleep_until(at).await.is_err() {
                tokio::time::sleep_until(at.into()).await;
            }
        }
        None => tokio::time::sleep_until(at.into()).await,
    }
}

fn on_datagram<R: Robot>(
    core: &mut PlantSession<R>,
    clock: &Clock,
    controller: SocketAddr,
    r: Received,
    buf: &[u8],
    timing: &mut PlantTiming,
    rec: &mut Option<record::PlantRecorder>,
) {
    let (now, rt) = clock.receipt();
    match r {
        Ok((n, from, stamp)) if from == controller => {
            // The command lands at the kernel's arrival instant: the model integrates to it
            // and switches there (never before its own clock), and the RTT ends there, so
            // neither carries this process's wake-up. How long the wake-up took is the
            // command-to-effect latency, kept apart.
            let age = shell::mmsg::stamp_age(stamp, rt);
            let at = shell::clock::arrival(now, rt, stamp);
            let faulty = fault::incoming(core.config().key.as_deref(), &buf[..n]);
            let applied = core.handle_datagram(at, faulty.as_deref().unwrap_or(&buf[..n]));
            if applied {
                if let Some(a) = age {
                    keep(&mut timing.cmd_latency, a);
                }
                if let Some(rtt) = core.last_rtt() {
                    keep_at_most(&mut timing.rtts, rtt, RTT_LOG_MAX);
                }
            }
            if let Some(r) = rec.as_mut() {
                let rtt = core.last_rtt().unwrap_or(f64::NAN);
                r.received(at.max(core.time()), &buf[..n], applied.then_some(rtt));
            }
        }
        Ok(_) => core.count_drop("wrong_source"),
        // ICMP port unreachable while the controller is not up yet, and the like.
        Err(_) => core.count_drop("socket_error"),
    }
}

/// Send the core's pending sensor packets, each stamped with the plant's clock as it leaves
/// (docs/PROTOCOL.md, "Timestamps").
async fn flush<R: Robot>(
    core: &mut PlantSession<R>,
    clock: &Clock,
    socket: &UdpSocket,
    to: SocketAddr,
    errors: &mut u64,
    rec: &mut Option<record::PlantRecorder>,
) {
    let key = core.config().key.clone();
    while let Some(mut pkt) = core.poll_transmit() {
        let now = common::plant_core::secs_to_ns(clock.now());
        proto::auth::stamp_send(key.as_deref(), &mut pkt, now);
        fault::outgoing(key.as_deref(), &mut pkt);
        if socket.send_to(&pkt, to).await.is_err() {
            *errors += 1;
        } else if let Some(r) = rec.as_mut() {
            r.sent(clock.now(), &pkt);
        }
    }
}

fn drain_rows<R: Robot>(
    core: &mut PlantSession<R>,
    csv: &mut Option<Box<dyn Write + Send>>,
    rec: &mut Option<record::PlantRecorder>,
) -> anyhow::Result<()> {
    while let Some(row) = core.poll_row() {
        if let Some(w) = csv.as_mut() {
            writeln!(w, "{}", row.to_csv())?;
        }
        if let Some(r) = rec.as_mut() {
            r.row(core, &row);
        }
    }
    Ok(())
}

fn print_progress<R: Robot>(core: &PlantSession<R>) {
    let pose = core.robot().pose();
    let s = core.path().nearest(pose.x, pose.y).d;
    let line = serde_json::json!({
        "t": core.time(),
        "s": s,
        "length": core.path().length(),
        "rtt": core.last_rtt(),
        "j1": core.j1(),
        "samples": core.counters().samples,
        "applied": core.counters().commands_applied,
    });
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "progress {line}");
    let _ = out.flush();
}
