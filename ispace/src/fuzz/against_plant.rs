//! `ispace fuzz plant --listen HOST:PORT`: the fuzzer as a controller. During the
//! fuzzing it answers every sample of the plant's session validly, with the command
//! `(0, 0)` (so the robot waits at the start of its path), and sends after each answer
//! the mutants derived from it; now and then it sends the answer late, after the next
//! one (periodic loop), or not at all (stop-and-wait: the plant resends). Every sample
//! must keep coming, numbered by one from the last. Then the scenario's own controller
//! core takes over ([`common::controller_core::ControllerCore`]) and drives the robot to
//! the goal: the plant ends its run there, and its summary (`--report`) must count every
//! datagram the fuzzer sent, each taken or dropped with a reason.

use super::mutate::Mutator;
use super::watch::{self, Watch};
use super::{drops_total, numbers, Common, FuzzReport, ValidRun, ANSWER_WAIT};
use common::controller_core::ControllerCore;
use proto::auth;
use proto::geom::Command;

use common::plant_core::{secs_to_ns, LoopMode, PlantMode};
use common::scenario::Resolved;
use proto::wire::{self, ControlPacket, Header, Packet, SensorPacket, FLAG_DONE, MAX_DATAGRAM};
use rand::Rng;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// Longest wait for the plant's first sample.
const FIRST_WAIT: Duration = Duration::from_secs(30);
/// Keyed: the most a mutant's header seq runs ahead of the fuzzer's own answers.
const SEQ_AHEAD: u64 = 1_000;

struct Fuzzer {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    key: Option<std::sync::Arc<proto::auth::Key>>,
    origin: Instant,
    sent: u64,
    received: u64,
    /// The plant's socket's kernel drops, as last read while it was open.
    kernel_drops: u64,
}

impl Fuzzer {
    fn now_ns(&self) -> u64 {
        (self.origin.elapsed().as_nanos() as u64).max(1)
    }

    fn send(&mut self, b: &[u8]) {
        if let Some(p) = self.peer {
            let _ = self.socket.send_to(b, p);
            self.sent += 1;
        }
    }

    /// The next datagram from the plant within `wait` (the first one from anywhere makes
    /// its sender the plant).
    fn recv(&mut self, wait: Duration) -> Option<Vec<u8>> {
        let end = Instant::now() + wait;
        let mut buf = [0u8; 2048];
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return None;
            }
            let _ = self.socket.set_read_timeout(Some(left));
            let Ok((n, from)) = self.socket.recv_from(&mut buf) else {
                continue;
            };
            if self.peer.is_some_and(|p| p != from) {
                continue;
            }
            self.peer = Some(from);
            self.received += 1;
            return Some(buf[..n].to_vec());
        }
    }

    /// Read the plant's socket's kernel drops (while it is open).
    fn look_kernel(&mut self) {
        if let Some(d) = self.peer.and_then(|p| watch::kernel_drops(p.port())) {
            self.kernel_drops = d;
        }
    }

    /// The valid answer to `sample`, numbered `seq`: the command `(0, 0)`.
    fn answer(&self, sample: &SensorPacket, seq: u64) -> ControlPacket {
        let now = self.now_ns();
        ControlPacket {
            header: Header {
                plant_id: sample.header.plant_id,
                epoch: sample.header.epoch,
                seq,
                send_time_ns: now,
            },
            echo_sample_seq: sample.sample_seq,
            echo_sample_time_ns: sample.sample_time_ns,
            cmd: Command::STOP,
            ctrl_recv_ns: now,
            ctrl_send_ns: now,
            flags: 0,
        }
    }

    /// `answer` on the wire, sealed when keyed.
    fn seal(&self, answer: &ControlPacket) -> Vec<u8> {
        let mut valid = Vec::with_capacity(MAX_DATAGRAM);
        wire::encode(&Packet::Control(*answer), &mut valid);
        if let Some(k) = &self.key {
            auth::seal(k, &mut valid);
        }
        valid
    }

    /// The plant's next sample within twice [`ANSWER_WAIT`], what is not one passed over.
    fn next_sample(&mut self) -> Option<SensorPacket> {
        loop {
            let b = self.recv(ANSWER_WAIT * 2)?;
            if let Some(s) = self.sample(&b) {
                return Some(s);
            }
        }
    }

    fn sample(&self, b: &[u8]) -> Option<SensorPacket> {
        match auth::decode_with_cookie(self.key.as_deref(), b) {
            Ok((Packet::Sensor(s), _)) => Some(s),
            _ => None,
        }
    }
}

pub fn run(socket: UdpSocket, resolved: &Resolved, c: &Common) -> anyhow::Result<FuzzReport> {
    let loop_mode = resolved.scenario.plant.loop_mode;
    let mut f = Fuzzer {
        socket,
        peer: None,
        key: resolved.key.clone(),
        origin: Instant::now(),
        sent: 0,
        received: 0,
        kernel_drops: 0,
    };
    let mut report = FuzzReport::new("plant", loop_mode, f.key.is_some(), resolved.scenario.seed);
    let Some(first) = f.recv(FIRST_WAIT).and_then(|b| f.sample(&b)) else {
        report
            .failures
            .push(format!("no sample from a plant within {FIRST_WAIT:?}"));
        return Ok(report);
    };
    let mut m = Mutator::new(
        resolved.scenario.seed,
        f.key.clone(),
        [2, 3, 4, first.header.plant_id ^ 1],
    );
    let mut watch = Watch::new(c.pid, c.datagrams);
    let started = Instant::now();
    let Fuzzed {
        sample,
        tx_seq,
        mut held,
        mutants,
    } = campaign(&mut f, &mut m, c, loop_mode, &mut watch, &mut report, first);
    report.fuzzed(started, mutants, f.sent, &m);
    let (rss, failure) = watch.finish();
    report.failures.extend(failure);
    report.rss = rss;
    if report.failures.is_empty() {
        // Held answers go too: every datagram the plant is sent is counted.
        if let Some(h) = held.take() {
            f.send(&h);
        }
        report.valid_after = drive(&mut f, resolved, &sample, tx_seq + SEQ_AHEAD);
        if !report.valid_after.completed {
            report.failures.push(
                "the plant did not end at the goal when driven there after the fuzzing".into(),
            );
        }
    }
    report.sent = f.sent;
    report.received = f.received;
    report.peer_kernel_drops = f.kernel_drops;
    if let Some(path) = &c.report {
        if let Some(pid) = c.pid {
            if !watch::gone(pid, Duration::from_secs(10)) {
                report
                    .failures
                    .push(format!("pid {pid} did not end its run"));
            }
        }
        account(&mut report, resolved, path);
    }
    Ok(report)
}

/// Where the fuzzing left the session: the plant's last sample, the last answer's seq, an
/// answer still held back, and the mutants sent.
struct Fuzzed {
    sample: SensorPacket,
    tx_seq: u64,
    held: Option<Vec<u8>>,
    mutants: u64,
}

/// The fuzzing from the plant's `first` sample: each round a valid answer (now and then
/// late or missing), a burst of its mutants, then the plant's next sample, which must be
/// numbered one above the last.
fn campaign(
    f: &mut Fuzzer,
    m: &mut Mutator,
    c: &Common,
    loop_mode: LoopMode,
    watch: &mut Watch,
    report: &mut FuzzReport,
    first: SensorPacket,
) -> Fuzzed {
    let (mut mutants, mut tx_seq, mut rounds) = (0u64, 0u64, 0u64);
    let mut held: Option<Vec<u8>> = None;
    let mut sample = first;
    let mut wrong_seq = 0u64;
    while mutants < c.datagrams {
        rounds += 1;
        report.probes += 1;
        tx_seq += if f.key.is_some() { SEQ_AHEAD + 1 } else { 1 };
        m.seq_cap = tx_seq + SEQ_AHEAD;
        let answer = f.answer(&sample, tx_seq);
        let valid = f.seal(&answer);
        // Order and timing: the answer late (periodic), or none (stop-and-wait).
        let choice = m.rng.gen_range(0..64);
        match loop_mode {
            LoopMode::Periodic if choice < 4 && held.is_none() => held = Some(valid),
            LoopMode::StopAndWait if choice == 0 => {}
            _ => {
                f.send(&valid);
                if let Some(h) = held.take() {
                    f.send(&h);
                }
            }
        }
        let spread = m.rng.gen_range(0..16) == 0;
        let n = c.burst.min((c.datagrams - mutants) as u32);
        mutants += m.burst(&Packet::Control(answer), None, n, spread, |b| f.send(b));
        if let Err(e) = watch.round(rounds, mutants) {
            report.failures.push(e);
            break;
        }
        // The plant's next sample (a resend in the stop-and-wait loop when unanswered).
        let Some(next) = f.next_sample() else {
            report.failures.push(format!(
                "after {mutants} mutants the plant stopped sampling (nothing for {:?})",
                ANSWER_WAIT * 2
            ));
            break;
        };
        if next.sample_seq != sample.sample_seq + 1 {
            wrong_seq += 1;
        } else {
            report.probes_answered += 1;
        }
        sample = next;
        if rounds % 16 == 0 {
            f.look_kernel();
        }
    }
    f.look_kernel();
    if wrong_seq > 0 {
        report.failures.push(format!(
            "{wrong_seq} samples were not numbered one above the last"
        ));
    }
    Fuzzed {
        sample,
        tx_seq,
        held,
        mutants,
    }
}

/// Drive the plant from `sample` on with the scenario's controller core (its replies
/// numbered above `seq_base`, as a restarted controller's are) until the plant went quiet
/// (it ended its run): completed if it was answered with `FLAG_DONE` or its last sample
/// was at the goal.
fn drive(f: &mut Fuzzer, resolved: &Resolved, sample: &SensorPacket, seq_base: u64) -> ValidRun {
    let started = Instant::now();
    let mut core: ControllerCore<SocketAddr> = ControllerCore::new(resolved.controller_config());
    core.set_seq_base(seq_base);
    let mut last = sample.pose;
    if let Some(k) = resolved.key.clone() {
        core.set_key(k);
    }
    let Some(peer) = f.peer else {
        return ValidRun::default();
    };
    let mut run = ValidRun::default();
    let mut next = Some(encode_sample(f, sample));
    let mut done = false;
    while started.elapsed() < Duration::from_secs(120) {
        let bytes = match next.take() {
            Some(b) => b,
            None => match f.recv(if done { ANSWER_WAIT } else { ANSWER_WAIT * 2 }) {
                Some(b) => b,
                None => break,
            },
        };
        if done {
            // The run is over at the plant: what it sent meanwhile is not answered.
            continue;
        }
        if let Some(s) = f.sample(&bytes) {
            last = s.pose;
        }
        f.look_kernel();
        let now = f.origin.elapsed().as_secs_f64();
        core.handle_datagram(now, peer, &bytes);
        run.samples += 1;
        while let Some((to, mut pkt)) = core.poll_transmit() {
            auth::stamp_send(
                f.key.as_deref(),
                &mut pkt,
                secs_to_ns(f.origin.elapsed().as_secs_f64()),
            );
            if let Ok(p) = auth::decode(f.key.as_deref(), &pkt) {
                let flags = match p {
                    Packet::Control(c) => c.flags,
                    Packet::Reference(r) => r.answer.flags,
                    Packet::Sensor(_) => 0,
                };
                done |= flags & FLAG_DONE != 0;
            }
            let _ = f.socket.send_to(&pkt, to);
            f.sent += 1;
        }
    }
    let r = 2.0 * resolved.scenario.goal_radius;
    run.reached_goal = resolved.path.at_goal(last.x, last.y, r);
    run.completed = done || run.reached_goal;
    run.seconds = started.elapsed().as_secs_f64();
    run
}

/// The plant's last sample as it came, handed to the controller core again (it is the
/// first sample the core sees; it was not counted a second time as received).
fn encode_sample(f: &mut Fuzzer, s: &SensorPacket) -> Vec<u8> {
    let mut b = Vec::with_capacity(MAX_DATAGRAM);
    wire::encode(&Packet::Sensor(*s), &mut b);
    if let Some(k) = &f.key {
        auth::seal(k, &mut b);
    }
    b
}

/// The plant's summary: every datagram it was handed is one the fuzzer sent, and each was
/// taken as a command, taken as a cookie, or dropped with a reason.
fn account(report: &mut FuzzReport, resolved: &Resolved, path: &std::path::Path) {
    let Some(v) = watch::read_report(path, Duration::from_secs(10)) else {
        report.failures.push(format!(
            "no summary in {} after the plant's run",
            path.display()
        ));
        return;
    };
    let n = numbers(&v);
    let get = |k: &str| n.get(k).copied().unwrap_or(0);
    let (datagrams, accepted, cookies, drops) = (
        get("datagrams"),
        get("accepted"),
        get("cookies"),
        drops_total(&n),
    );
    let mut ok = true;
    let kernel = report.peer_kernel_drops;
    if datagrams + kernel != report.sent {
        ok = false;
        report.failures.push(format!(
            "the plant counted {datagrams} datagrams and its kernel dropped {kernel}, the fuzzer sent {}",
            report.sent
        ));
    }
    // A playout buffer counts a held command overtaken later once more, as superseded.
    let holds = matches!(
        resolved.middleware_spec().plant_mode(),
        PlantMode::Hold { .. }
    );
    let dropped = if holds {
        drops - get("drops.superseded")
    } else {
        drops
    };
    if !holds && accepted + cookies + dropped != datagrams {
        ok = false;
        report.failures.push(format!(
            "{accepted} accepted + {cookies} cookies + {dropped} drops != {datagrams} datagrams"
        ));
    }
    if v["reached_goal"].as_bool() != Some(true) {
        ok = false;
        report.failures.push(format!(
            "the plant's run ended without reaching the goal ({})",
            v["finish"]
        ));
    }
    report.valid_after.j = v["j"].as_f64().unwrap_or(f64::NAN);
    report.peer = n;
    report.accounted = Some(ok);
}
