//! `ispace fuzz controller HOST:PORT`: the fuzzer as plants. A probe session (its own
//! plant id, never mutated) is the valid session that must be answered throughout: each
//! of its samples is answered once, in order, echoing it; in the stop-and-wait loop each
//! is awaited before the next round, in the periodic loop several are in flight and they
//! are awaited every [`PERIODIC_WINDOW`] rounds. Its answer is also the barrier: the
//! controller reads its socket in order, so once it comes every datagram before it was
//! handled. A fuzzed session (another plant id) sends a valid sample each round, and the
//! mutants are derived from it; when the mutants have left it unanswerable (a sample seq
//! pushed far ahead, its replay window moved) it starts a new epoch, as a restarted plant
//! would. After the fuzzing a third plant runs a whole session ([`valid_session`]).

use super::mutate::Mutator;
use super::watch::{self, Watch};
use super::{drops_total, numbers, Common, FuzzReport, ValidRun, ANSWER_WAIT};
use common::plant_core::{secs_to_ns, LoopMode, PlantCore};
use common::scenario::Resolved;
use proto::auth::{self, Key};
use proto::cookie::{self, Cookie};
use proto::geom::{Command, Pose};
use proto::wire::{self, Header, Packet, SensorPacket, MAX_DATAGRAM};
use rand::Rng;
use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Periodic loop: probe samples sent between two waits for their answers.
const PERIODIC_WINDOW: u64 = 4;
/// Plant ids: the probe's, the fuzzed session's (many bits apart, so no single flipped
/// bit turns one into the other), the few a field mutation may give, the run after's.
const PROBE_ID: u32 = 0x7000_0001;
const FUZZED_ID: u32 = 0x0F0F_0F0F;
const OTHER_IDS: [u32; 4] = [2, 3, 0x0F0F_0F0E, 0x8F0F_0F0F];
const AFTER_ID: u32 = 0x5A5A_0001;

/// One plant session of the fuzzer.
struct Session {
    plant_id: u32,
    epoch: u64,
    seq: u64,
    sample_seq: u64,
    /// The controller's cookie, sent until an answer comes (keyed).
    cookie: Option<Cookie>,
    /// The last answer taken: reported applied in the next samples.
    applied: (u64, Command),
    /// Samples awaiting their answer: sample seq and time.
    outstanding: VecDeque<(u64, u64)>,
    /// An answer (or a cookie reply) came since the last look.
    heard: bool,
    last: Option<SensorPacket>,
}

impl Session {
    fn new(plant_id: u32, epoch: u64) -> Self {
        Self {
            plant_id,
            epoch,
            seq: 0,
            sample_seq: 0,
            cookie: None,
            applied: (0, Command::STOP),
            outstanding: VecDeque::new(),
            heard: false,
            last: None,
        }
    }

    fn sample(&mut self, now_ns: u64, pose: Pose) -> SensorPacket {
        self.seq += 1;
        self.sample_seq += 1;
        let header = Header {
            plant_id: self.plant_id,
            epoch: self.epoch,
            seq: self.seq,
            send_time_ns: now_ns,
        };
        let s = wire::samples::probe(header, self.sample_seq, pose, self.applied);
        self.last = Some(s);
        s
    }

    fn restart(&mut self) {
        *self = Session::new(self.plant_id, self.epoch + 1);
    }

    /// At a settled point: a session the mutants left unanswerable starts a new epoch
    /// (true then); either way the next window starts unheard.
    fn renew(&mut self) -> bool {
        let dead = !self.heard;
        if dead {
            self.restart();
        }
        self.heard = false;
        dead
    }
}

struct Fuzzer {
    socket: UdpSocket,
    target: SocketAddr,
    key: Option<Arc<Key>>,
    origin: Instant,
    pose: Pose,
    probe: Session,
    fuzzed: Session,
    sent: u64,
    received: u64,
    probes: u64,
    probes_answered: u64,
    /// A probe answer that was not the one owed next (each line once).
    probe_faults: Vec<String>,
}

impl Fuzzer {
    fn new(socket: UdpSocket, target: SocketAddr, resolved: &Resolved, epoch: u64) -> Self {
        Fuzzer {
            socket,
            target,
            key: resolved.key.clone(),
            origin: Instant::now(),
            pose: resolved.path.start_pose(),
            probe: Session::new(PROBE_ID, epoch),
            fuzzed: Session::new(FUZZED_ID, epoch),
            sent: 0,
            received: 0,
            probes: 0,
            probes_answered: 0,
            probe_faults: Vec::new(),
        }
    }

    /// Count what still arrives from the target within 50 ms (answers to the last mutants
    /// are all in: the probe came after them).
    fn count_late(&mut self) {
        let _ = self
            .socket
            .set_read_timeout(Some(Duration::from_millis(50)));
        let mut buf = [0u8; 2048];
        while let Ok((_, from)) = self.socket.recv_from(&mut buf) {
            if from == self.target {
                self.received += 1;
            }
        }
    }

    fn now_ns(&self) -> u64 {
        (self.origin.elapsed().as_nanos() as u64).max(1)
    }

    fn seal(&self, s: &SensorPacket, cookie: Option<&Cookie>) -> Vec<u8> {
        let mut b = Vec::with_capacity(MAX_DATAGRAM);
        proto::wire::encode(&Packet::Sensor(*s), &mut b);
        if let Some(k) = &self.key {
            auth::seal_with_cookie(k, cookie, &mut b);
        }
        b
    }

    fn send(&mut self, b: &[u8]) {
        // A send error (ICMP from a peer gone) shows up as missing answers.
        let _ = self.socket.send_to(b, self.target);
        self.sent += 1;
    }

    /// The next probe sample, sent.
    fn send_probe(&mut self) {
        let s = self.probe.sample(self.now_ns(), self.pose);
        let b = self.seal(&s, self.probe.cookie.as_ref());
        self.probe
            .outstanding
            .push_back((s.sample_seq, s.sample_time_ns));
        self.probes += 1;
        self.send(&b);
    }

    /// The fuzzed session's next valid sample, sent; returned for the mutants.
    fn send_fuzzed(&mut self) -> SensorPacket {
        let s = self.fuzzed.sample(self.now_ns(), self.pose);
        let b = self.seal(&s, self.fuzzed.cookie.as_ref());
        self.send(&b);
        s
    }

    /// One round: now and then a pause first, the fuzzed session's next valid sample and
    /// `n` mutants of it (now and then spread out), then the next probe sample. Returns
    /// the mutants sent.
    fn round(&mut self, m: &mut Mutator, n: u32) -> u64 {
        if m.rng.gen_range(0..64) == 0 {
            std::thread::sleep(Duration::from_micros(m.rng.gen_range(100..20_000)));
        }
        let spread = m.rng.gen_range(0..16) == 0;
        let base = Packet::Sensor(self.send_fuzzed());
        let cookie = self.fuzzed.cookie;
        let sent = m.burst(&base, cookie.as_ref(), n, spread, |b| self.send(b));
        self.send_probe();
        sent
    }

    /// Handle what arrives until every probe sample is answered or [`ANSWER_WAIT`] passes
    /// without progress; false then. A cookie reply to the probe sends its samples again
    /// with the cookie.
    fn settle(&mut self) -> bool {
        let mut buf = [0u8; 2048];
        let mut deadline = Instant::now() + ANSWER_WAIT;
        while !self.probe.outstanding.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            let _ = self.socket.set_read_timeout(Some(left));
            let Ok((n, from)) = self.socket.recv_from(&mut buf) else {
                continue;
            };
            if from != self.target {
                continue;
            }
            self.received += 1;
            if self.on_datagram(&buf[..n]) {
                deadline = Instant::now() + ANSWER_WAIT;
            }
        }
        true
    }

    /// One datagram from the controller; true if it answered a probe sample.
    fn on_datagram(&mut self, b: &[u8]) -> bool {
        if let Some(k) = self.key.clone() {
            if cookie::is_reply(b) {
                let Ok(r) = cookie::open_reply(&k, b) else {
                    return false;
                };
                if (r.plant_id, r.epoch) == (self.fuzzed.plant_id, self.fuzzed.epoch) {
                    self.fuzzed.cookie = Some(r.cookie);
                    self.fuzzed.heard = true;
                }
                if (r.plant_id, r.epoch) == (self.probe.plant_id, self.probe.epoch) {
                    // Every probe sample outstanding again, with the cookie.
                    self.probe.cookie = Some(r.cookie);
                    let again: Vec<(u64, u64)> = self.probe.outstanding.drain(..).collect();
                    self.probe.sample_seq = again.first().map_or(0, |a| a.0 - 1);
                    for _ in again {
                        self.send_probe();
                        self.probes -= 1;
                    }
                    return true;
                }
                return false;
            }
        }
        let answer = match auth::decode(self.key.as_deref(), b) {
            Ok(Packet::Control(c)) => c,
            Ok(Packet::Reference(r)) => r.answer,
            _ => return false,
        };
        let h = answer.header;
        if (h.plant_id, h.epoch) == (self.fuzzed.plant_id, self.fuzzed.epoch) {
            self.fuzzed.heard = true;
            self.fuzzed.cookie = None;
            self.fuzzed.applied = (answer.echo_sample_seq, answer.cmd);
            return false;
        }
        if (h.plant_id, h.epoch) != (self.probe.plant_id, self.probe.epoch) {
            return false;
        }
        match self.probe.outstanding.front() {
            Some(&(seq, t)) if answer.echo_sample_seq == seq && answer.echo_sample_time_ns == t => {
                self.probe.outstanding.pop_front();
                self.probe.cookie = None;
                self.probe.applied = (seq, answer.cmd);
                self.probes_answered += 1;
                true
            }
            owed => {
                let line = format!(
                    "the probe session got an answer to sample {} while sample {:?} was owed",
                    answer.echo_sample_seq,
                    owed.map(|o| o.0)
                );
                if self.probe_faults.len() < 10 {
                    self.probe_faults.push(line);
                }
                false
            }
        }
    }
}

pub fn run(target: SocketAddr, resolved: &Resolved, c: &Common) -> anyhow::Result<FuzzReport> {
    let bind: SocketAddr = if target.is_ipv4() {
        "0.0.0.0:0"
    } else {
        "[::]:0"
    }
    .parse()?;
    let (loop_mode, seed) = (resolved.scenario.plant.loop_mode, resolved.scenario.seed);
    let mut f = Fuzzer::new(UdpSocket::bind(bind)?, target, resolved, 1_000 + seed);
    let mut m = Mutator::new(seed, f.key.clone(), OTHER_IDS);
    let mut report = FuzzReport::new("controller", loop_mode, f.key.is_some(), seed);
    // The valid sessions start: the probe answered, the fuzzed session's first sample.
    f.send_probe();
    if !f.settle() {
        report.failures.push(format!(
            "the controller at {target} does not answer a valid session (nothing within {:?})",
            ANSWER_WAIT
        ));
        return Ok(report);
    }
    let mut watch = Watch::new(c.pid, c.datagrams);
    let started = Instant::now();
    let (mut round, mut mutants, mut restarts) = (0u64, 0u64, 0u64);
    while mutants < c.datagrams {
        round += 1;
        let n = c.burst.min((c.datagrams - mutants) as u32);
        mutants += f.round(&mut m, n);
        let settle = loop_mode == LoopMode::StopAndWait || round % PERIODIC_WINDOW == 0;
        if settle {
            if !f.settle() {
                report.failures.push(format!(
                    "after {mutants} mutants the controller stopped answering the valid session ({} probe samples unanswered for {:?})",
                    f.probe.outstanding.len(),
                    ANSWER_WAIT
                ));
                break;
            }
            restarts += u64::from(f.fuzzed.renew());
        }
        if let Err(e) = watch.round(round, mutants) {
            report.failures.push(e);
            break;
        }
    }
    if !f.settle() && report.failures.is_empty() {
        report
            .failures
            .push("the last probe samples were not answered".into());
    }
    report.fuzzed(started, mutants, f.sent, &m);
    report.probes = f.probes;
    report.probes_answered = f.probes_answered;
    report.failures.append(&mut f.probe_faults);
    tracing::debug!(restarts, "fuzzed session epochs");

    // A whole valid session after the fuzzing, from a new plant.
    let (valid, sent, received) = valid_session(target, bind, resolved)?;
    f.sent += sent;
    f.received += received;
    if !valid.completed {
        report
            .failures
            .push("a valid session after the fuzzing did not reach the goal".into());
    }
    report.valid_after = valid;
    let (rss, failure) = watch.finish();
    report.failures.extend(failure);
    report.rss = rss;
    f.count_late();
    report.sent = f.sent;
    report.received = f.received;
    report.peer_kernel_drops = watch::kernel_drops(target.port()).unwrap_or(0);
    if let (Some(pid), Some(path)) = (c.pid, &c.report) {
        account(&mut report, pid, path);
    }
    Ok(report)
}

/// Stop the controller and check its report: every datagram it received is one it was
/// sent, and each was answered, answered with a cookie reply, or dropped with a reason.
fn account(report: &mut FuzzReport, pid: u32, path: &std::path::Path) {
    if !watch::stop(pid, Duration::from_secs(10)) {
        report
            .failures
            .push(format!("pid {pid} did not stop on SIGTERM"));
        return;
    }
    let Some(v) = watch::read_report(path, Duration::from_secs(5)) else {
        report.failures.push(format!(
            "no report in {} after the controller stopped",
            path.display()
        ));
        return;
    };
    let counters = numbers(&v["counters"]);
    let get = |k: &str| counters.get(k).copied().unwrap_or(0);
    let (received, replies, cookies, drops) = (
        get("received"),
        get("replies"),
        get("cookie_replies"),
        drops_total(&counters),
    );
    let mut ok = true;
    let kernel = report.peer_kernel_drops;
    if received + kernel != report.sent {
        ok = false;
        report.failures.push(format!(
            "the controller counted {received} datagrams received and its kernel dropped {kernel}, the fuzzer sent {}",
            report.sent
        ));
    }
    if replies + cookies + drops != received {
        ok = false;
        report.failures.push(format!(
            "{replies} replies + {cookies} cookie replies + {drops} drops != {received} received"
        ));
    }
    if replies + cookies != report.received {
        ok = false;
        report.failures.push(format!(
            "the controller counted {} replies and cookie replies, the fuzzer received {}",
            replies + cookies,
            report.received
        ));
    }
    report.peer = counters;
    report.accounted = Some(ok);
}

/// A plant session from start to goal against the controller (the scenario's plant, a new
/// plant id and socket), on the wall clock: what it found, datagrams sent and received.
fn valid_session(
    target: SocketAddr,
    bind: SocketAddr,
    resolved: &Resolved,
) -> anyhow::Result<(ValidRun, u64, u64)> {
    let socket = UdpSocket::bind(bind)?;
    let mut cfg = resolved.plant_config(&common::baseline::weights(resolved));
    cfg.plant_id = AFTER_ID;
    cfg.epoch = 1;
    let cap = cfg.max_time.min(120.0);
    cfg.max_time = cap;
    let key = cfg.key.clone();
    let mut core = PlantCore::new(cfg, resolved.robot.clone(), (*resolved.path).clone());
    let origin = Instant::now();
    let (mut sent, mut received) = (0u64, 0u64);
    let mut buf = [0u8; 2048];
    loop {
        let now = origin.elapsed().as_secs_f64();
        core.handle_timeout(now);
        while let Some(mut pkt) = core.poll_transmit() {
            proto::auth::stamp_send(
                key.as_deref(),
                &mut pkt,
                secs_to_ns(origin.elapsed().as_secs_f64()),
            );
            let _ = socket.send_to(&pkt, target);
            sent += 1;
        }
        while core.poll_row().is_some() {}
        if core.finished().is_some() || now > cap + 1.0 {
            break;
        }
        let wake = core.poll_timeout().unwrap_or(now + 0.01);
        let wait = (wake - origin.elapsed().as_secs_f64()).clamp(1e-4, 0.05);
        let _ = socket.set_read_timeout(Some(Duration::from_secs_f64(wait)));
        if let Ok((n, from)) = socket.recv_from(&mut buf) {
            if from == target {
                received += 1;
                core.handle_datagram(origin.elapsed().as_secs_f64(), &buf[..n]);
            }
        }
    }
    let s = core.summary();
    Ok((
        ValidRun {
            completed: s.reached_goal,
            reached_goal: s.reached_goal,
            samples: s.samples,
            j: s.j,
            seconds: origin.elapsed().as_secs_f64(),
        },
        sent,
        received,
    ))
}
