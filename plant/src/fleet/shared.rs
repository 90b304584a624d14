//! The fleet over K shared sockets (`plant --fleet N --fleet-sockets K`): K worker
//! threads, each owning one socket and every K-th plant (plant k on worker k mod K, so each
//! worker's ticks are spread over the whole period). The controller keys sessions by
//! (address, plant id), so plants sharing a socket are still separate sessions.
//!
//! A worker is a plain loop over the I/O-free [`PlantCore`]s (the same state machine as
//! a single plant: stop-and-wait, resends, watchdog, summaries): it fires the ticks that
//! are due (a min-heap of deadlines), sends every sensor packet produced with one
//! `sendmmsg` per round, waits in `ppoll` for the socket or the next deadline, and drains
//! the socket with `recvmmsg`, handing each command to its plant by the header's plant
//! id (bytes 6..10 of every datagram, docs/PROTOCOL.md). Plant k runs on its own clock,
//! started `k * stagger` after the fleet's start. Datagrams not from the controller go to
//! their plant as `wrong_source`; those naming no plant of this worker are counted
//! `unknown_plant`.

use crate::{keep_at_most, PlantTiming, RTT_LOG_MAX};
use common::plant_core::{secs_to_ns, PlantConfig, PlantCore, PlantSummary};
use proto::drops::DropCounters;
use shell::mmsg::{RecvBatch, SendBatch};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Datagrams per `recvmmsg` / `sendmmsg`.
const BATCH: usize = 64;

/// Longest `ppoll` wait (s), so a stop request is seen promptly.
const MAX_WAIT: f64 = 0.02;

/// Timing samples kept per plant (about 11 minutes of ticks at 10 ms).
const MAX_SAMPLES: usize = 1 << 16;

/// Kernel socket buffers asked for (capped by `rmem_max` / `wmem_max`).
const SOCKET_BUFFER: libc::c_int = 4 << 20;

/// Everything a worker needs.
pub(super) struct WorkerPlan {
    /// Fleet index `k` of each plant of this worker, and its configuration.
    pub plants: Vec<(usize, PlantConfig)>,
    pub robot: common::ugv::UgvParams,
    pub path: common::path::Path,
    pub controller: SocketAddr,
    pub socket: UdpSocket,
    /// Plant id of fleet index 0, and the number of workers (plant id -> index).
    pub base_id: u32,
    pub workers: usize,
    pub worker: usize,
    pub stagger: f64,
    pub start: Instant,
}

/// What a worker returns per plant: fleet index, summary, timing.
pub(super) type PlantResult = (usize, PlantSummary, PlantTiming);

/// What a worker returns: its plants' results and its own drop counters.
pub(super) struct WorkerResult {
    pub plants: Vec<PlantResult>,
    pub drops: DropCounters,
    pub send_errors: u64,
}

struct Slot {
    k: usize,
    core: PlantCore,
    /// This plant's clock: fleet time minus `offset`.
    offset: f64,
    started: bool,
    done: bool,
    timing: PlantTiming,
}

/// Run one worker until its plants have all finished or `stop` is set (then they stop).
pub(super) fn run_worker(plan: WorkerPlan, stop: Arc<AtomicBool>) -> anyhow::Result<WorkerResult> {
    let mut w = Worker::new(plan)?;
    while !w.all_done() && !stop.load(Ordering::Relaxed) {
        w.fire_due_ticks();
        w.end_round();
        if w.all_done() {
            break;
        }
        w.wait();
        w.drain();
        w.end_round();
    }
    Ok(w.stop_all())
}

/// One worker's state: its plants, their deadlines, the socket and its batches.
struct Worker {
    slots: Vec<Slot>,
    /// Min-heap of (deadline key, slot): see [`key`].
    heap: BinaryHeap<Reverse<(u64, usize)>>,
    rx: RecvBatch,
    tx: SendBatch,
    drops: DropCounters,
    send_errors: u64,
    /// Plants done (finished, or never to tick again).
    finished: usize,
    /// Plants that ticked or received this round: they prestep once it is sent.
    touched: Vec<usize>,
    controller: SocketAddr,
    /// Kept open for `fd`.
    _socket: UdpSocket,
    fd: RawFd,
    start: Instant,
    base_id: u32,
    workers: usize,
    worker: usize,
}

/// Heap key of a deadline: its bits (for non-negative floats, ordered as the numbers).
fn key(t: f64) -> u64 {
    t.max(0.0).to_bits()
}

/// Seconds since `start` (fleet time).
fn secs_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64()
}

impl Worker {
    /// Set the socket up and every plant due at its offset.
    fn new(plan: WorkerPlan) -> anyhow::Result<Self> {
        let WorkerPlan {
            plants,
            robot,
            path,
            controller,
            socket,
            base_id,
            workers,
            worker,
            stagger,
            start,
        } = plan;
        socket.set_nonblocking(true)?;
        let fd = socket.as_raw_fd();
        shell::mmsg::set_buffers(fd, SOCKET_BUFFER);
        if let Err(e) = crate::stamped::enable_timestamps(&socket) {
            tracing::debug!("SO_TIMESTAMPNS refused ({e}): no command-latency figures");
        }
        let slots: Vec<Slot> = plants
            .into_iter()
            .map(|(k, cfg)| Slot {
                k,
                core: PlantCore::new(cfg, robot.clone(), path.clone()),
                offset: k as f64 * stagger,
                started: false,
                done: false,
                timing: PlantTiming {
                    timer: "fleet-shared(ppoll)".into(),
                    ..PlantTiming::default()
                },
            })
            .collect();
        let heap = slots
            .iter()
            .enumerate()
            .map(|(i, s)| Reverse((key(s.offset), i)))
            .collect();
        let total = slots.len();
        Ok(Worker {
            slots,
            heap,
            rx: RecvBatch::new(BATCH),
            tx: SendBatch::new(BATCH),
            drops: DropCounters::new(),
            send_errors: 0,
            finished: 0,
            touched: Vec::with_capacity(total),
            controller,
            _socket: socket,
            fd,
            start,
            base_id,
            workers,
            worker,
        })
    }

    fn all_done(&self) -> bool {
        self.finished >= self.slots.len()
    }

    /// Fire the ticks due now.
    fn fire_due_ticks(&mut self) {
        let t = secs_since(self.start);
        while let Some(&Reverse((at, i))) = self.heap.peek() {
            if at > key(t) {
                break;
            }
            self.heap.pop();
            self.tick(i);
        }
    }

    /// Plant `i`'s tick: queue its sensor packet and push its next deadline, or mark it
    /// done when it has none.
    fn tick(&mut self, i: usize) {
        let s = &mut self.slots[i];
        // Each plant's own clock reading: the earlier plants of this round took time,
        // and its sample instant (where its RTT starts) is when it is taken.
        let mut local = (secs_since(self.start) - s.offset).max(0.0);
        if s.started {
            if let Some(due) = s.core.poll_timeout() {
                keep_at_most(&mut s.timing.tick_late, local - due, MAX_SAMPLES);
                // `t - offset` may round just below the deadline that made the key
                // due: the tick is then exactly at the deadline (always progress).
                local = local.max(due);
            }
        }
        s.started = true;
        s.core.handle_timeout(local);
        self.touched.push(i);
        self.send_queued(i);
        let s = &self.slots[i];
        match s.core.poll_timeout() {
            Some(due) if s.core.finished().is_none() => {
                self.heap.push(Reverse((key(s.offset + due), i)));
            }
            _ => self.mark_done(i),
        }
    }

    /// Plant `i`'s queued packets stamped and batched for sending; its rows consumed.
    fn send_queued(&mut self, i: usize) {
        let now = secs_since(self.start);
        let s = &mut self.slots[i];
        queue(
            s,
            now,
            self.controller,
            &mut self.tx,
            self.fd,
            &mut self.send_errors,
        );
        while s.core.poll_row().is_some() {}
    }

    /// Plant `i` has finished: counted once.
    fn mark_done(&mut self, i: usize) {
        let s = &mut self.slots[i];
        if !s.done {
            s.done = true;
            self.finished += 1;
        }
    }

    /// Send the round's packets, then let the plants touched prestep.
    fn end_round(&mut self) {
        flush(&mut self.tx, self.fd, &mut self.send_errors);
        prestep(&mut self.slots, &mut self.touched);
    }

    /// Wait for a datagram or the next deadline.
    fn wait(&self) {
        let wait = self
            .heap
            .peek()
            .map(|Reverse((at, _))| f64::from_bits(*at) - secs_since(self.start))
            .unwrap_or(MAX_WAIT)
            .clamp(0.0, MAX_WAIT);
        if wait > 0.0 {
            wait_readable(self.fd, wait);
        }
    }

    /// Drain the socket, handing each datagram to its plant.
    fn drain(&mut self) {
        loop {
            match self.rx.recv(self.fd) {
                Ok(n) => {
                    // One instant on both clocks for the whole batch: each datagram's age
                    // is measured from it (an age read later, after the batch's earlier
                    // datagrams were handled, put arrivals too early, before their
                    // samples were even taken: negative RTTs the controller rejected).
                    let (_, t, rt) = shell::clock::receipt(self.start);
                    for j in 0..n {
                        self.receive(j, t, rt);
                    }
                    if n < self.rx.capacity() {
                        break;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP errors (controller not up yet) and the like.
                Err(_) => {
                    self.drops.count("socket_error");
                    break;
                }
            }
        }
    }

    /// Datagram `j` of the batch received at fleet time `t` (realtime `rt`, ns).
    fn receive(&mut self, j: usize, t: f64, rt: i128) {
        let r = self.rx.get(j);
        let total = self.slots.len();
        let Some(i) = slot_of(r.bytes, self.base_id, self.workers, self.worker, total) else {
            self.drops.count("unknown_plant");
            return;
        };
        self.touched.push(i);
        let s = &mut self.slots[i];
        if r.from != Some(self.controller) {
            s.core.count_drop("wrong_source");
            return;
        }
        // At the kernel's arrival instant, as the single plant does.
        let age = shell::mmsg::stamp_age(r.stamp_ns, rt);
        let at = shell::clock::arrival(t, rt, r.stamp_ns) - s.offset;
        if s.core.handle_datagram(at, r.bytes) {
            if let Some(a) = age {
                keep_at_most(&mut s.timing.cmd_latency, a, MAX_SAMPLES);
            }
            if let Some(rtt) = s.core.last_rtt() {
                keep_at_most(&mut s.timing.rtts, rtt, RTT_LOG_MAX);
            }
        }
        // A command can finish the run (the controller's done flag).
        self.send_queued(i);
        if self.slots[i].core.finished().is_some() {
            self.mark_done(i);
        }
    }

    /// Stop whatever still runs (the robot ends stopped), then report.
    fn stop_all(mut self) -> WorkerResult {
        let t = secs_since(self.start);
        for i in 0..self.slots.len() {
            let s = &mut self.slots[i];
            s.core.stop((t - s.offset).max(0.0));
            self.send_queued(i);
        }
        flush(&mut self.tx, self.fd, &mut self.send_errors);
        let plants = self
            .slots
            .into_iter()
            .map(|s| (s.k, s.core.summary(), s.timing))
            .collect();
        WorkerResult {
            plants,
            drops: self.drops,
            send_errors: self.send_errors,
        }
    }
}

/// The slot of the plant a datagram names (plant id at bytes 6..10, little-endian), if it
/// is one of this worker's.
fn slot_of(
    bytes: &[u8],
    base_id: u32,
    workers: usize,
    worker: usize,
    total: usize,
) -> Option<usize> {
    let id = u32::from_le_bytes(bytes.get(6..10)?.try_into().ok()?);
    let k = id.wrapping_sub(base_id) as usize;
    if k % workers != worker {
        return None;
    }
    let i = k / workers;
    (i < total).then_some(i)
}

/// Move the plant's pending sensor packets into the send batch (sending when it fills),
/// stamped with its clock (fleet time `now` less its offset, s) as they leave
/// (docs/PROTOCOL.md, "Timestamps").
fn queue(s: &mut Slot, now: f64, to: SocketAddr, tx: &mut SendBatch, fd: RawFd, errors: &mut u64) {
    let (core, local) = (&mut s.core, (now - s.offset).max(0.0));
    let key = core.config().key.clone();
    while let Some(mut pkt) = core.poll_transmit() {
        proto::auth::stamp_send(key.as_deref(), &mut pkt, secs_to_ns(local));
        if tx.is_full() {
            flush(tx, fd, errors);
        }
        if !tx.push(&pkt, to) {
            *errors += 1;
        }
    }
}

/// Idle work once a round's packets are sent: each plant that ticked or received presteps
/// to its next tick ([`PlantCore::handle_idle`]).
fn prestep(slots: &mut [Slot], touched: &mut Vec<usize>) {
    for i in touched.drain(..) {
        slots[i].core.handle_idle();
    }
}

/// Send everything queued, waiting for the socket when its buffer is full.
fn flush(tx: &mut SendBatch, fd: RawFd, errors: &mut u64) {
    let mut stalls = 0;
    while tx.pending() > 0 {
        match tx.send(fd) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                stalls += 1;
                if stalls > 100 {
                    // The kernel would not take them for ~0.1 s: give them up, counted.
                    *errors += tx.pending() as u64;
                    *tx = SendBatch::new(BATCH);
                    return;
                }
                wait_writable(fd, 0.001);
            }
            Err(_) => *errors += 1,
        }
    }
}

fn ppoll(fd: RawFd, events: libc::c_short, secs: f64) {
    let mut p = libc::pollfd {
        fd,
        events,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: secs as libc::time_t,
        tv_nsec: ((secs.fract()) * 1e9) as libc::c_long,
    };
    // SAFETY: one valid pollfd and a timespec we own; no signal mask.
    unsafe {
        libc::ppoll(&mut p, 1, &ts, std::ptr::null());
    }
}

fn wait_readable(fd: RawFd, secs: f64) {
    ppoll(fd, libc::POLLIN, secs)
}

fn wait_writable(fd: RawFd, secs: f64) {
    ppoll(fd, libc::POLLOUT, secs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::geom::Command;
    use proto::wire::{encode, ControlPacket, Header, Packet};

    #[test]
    fn plant_id_is_read_from_the_header_bytes() {
        let pkt = Packet::Control(ControlPacket {
            header: Header {
                plant_id: 1007,
                epoch: 3,
                seq: 9,
                send_time_ns: 11,
            },
            echo_sample_seq: 1,
            echo_sample_time_ns: 2,
            cmd: Command::STOP,
            ctrl_recv_ns: 4,
            ctrl_send_ns: 5,
            flags: 0,
        });
        let mut buf = Vec::new();
        encode(&pkt, &mut buf);
        // base 1000, 2 workers: plant 1007 is index 7, worker 1, slot 3
        assert_eq!(slot_of(&buf, 1000, 2, 1, 10), Some(3));
        assert_eq!(slot_of(&buf, 1000, 2, 0, 10), None);
        assert_eq!(slot_of(&buf, 1000, 2, 1, 3), None);
        assert_eq!(slot_of(&buf[..8], 1000, 2, 1, 10), None);
        assert_eq!(slot_of(&buf, 2000, 2, 1, 10), None);
    }
}
