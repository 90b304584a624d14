//! Warming the kernel's UDP path before a send that is known in advance.
//!
//! On this project's 2-vCPU guest a datagram sent after tens of milliseconds without traffic
//! costs ~40 us more per hop than one sent a millisecond after the last (`bench gaps`): the
//! host's other tenants have evicted the network code and data from the caches, and spinning
//! or system calls do not keep them (docs/PERFORMANCE.md). What does is traffic: one tiny
//! datagram through loopback to a private socket, and reading it back, pulls the send path
//! (UDP, IP, loopback, the receive softirq) and the receive path of this CPU back into the
//! caches. A sender that knows when its next datagram leaves (the proxy's releases, the
//! plant's ticks) calls [`PathWarmer::warm`] a little before, when the path has been idle.
//! The datagram never leaves this process's own socket.
//!
//! A receiver cannot know when its next datagram comes; [`KeepWarm`] is a background thread
//! that warms the path every period while no traffic passed (the controller's, `--no-keep-warm`
//! turns it off).

use std::io;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A path that carried traffic (or was warmed) less than this long ago is warm: the
/// proxy, the plant and the controller warm only paths idle for longer.
pub const IDLE: Duration = Duration::from_millis(1);

/// A private loopback socket connected to itself.
#[derive(Debug)]
pub struct PathWarmer {
    sock: UdpSocket,
    sent: u64,
    last: Option<Instant>,
}

impl PathWarmer {
    pub fn new() -> io::Result<Self> {
        let sock = UdpSocket::bind("127.0.0.1:0")?;
        sock.connect(sock.local_addr()?)?;
        sock.set_nonblocking(true)?;
        Ok(Self {
            sock,
            sent: 0,
            last: None,
        })
    }

    /// [`PathWarmer::warm`], unless this warmer did within [`IDLE`].
    pub fn warm_if_idle(&mut self) {
        if self.last.is_none_or(|t| t.elapsed() >= IDLE) {
            self.warm();
        }
    }

    /// Send one byte to the socket itself and read it back (loopback delivers it within
    /// the send). Errors are ignored: warming is an optimisation.
    pub fn warm(&mut self) {
        let mut b = [0u8; 8];
        if self.sock.send(&[0]).is_ok() {
            self.sent += 1;
        }
        // Drain whatever is there (normally exactly the byte just sent).
        while self.sock.recv(&mut b).is_ok() {}
        self.last = Some(Instant::now());
    }

    /// Warm-up datagrams sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }
}

/// A thread that warms the path every `period` (the controller's: [`IDLE`]) unless `traffic` (a count the owner bumps
/// for every datagram it handles) moved since its last look. Stopped by [`KeepWarm::stop`]
/// or when dropped.
#[derive(Debug)]
pub struct KeepWarm {
    stop: Arc<AtomicBool>,
    warmed: Arc<AtomicU64>,
    handle: Option<JoinHandle<u64>>,
}

/// The keep-warm thread's decision at each look: warm when `traffic` has not moved since the
/// last look (`seen`, updated).
fn idle_since_last_look(seen: &mut u64, traffic: u64) -> bool {
    let idle = traffic == *seen;
    *seen = traffic;
    idle
}

impl KeepWarm {
    pub fn spawn(period: Duration, traffic: Arc<AtomicU64>) -> io::Result<Self> {
        let mut w = PathWarmer::new()?;
        let stop = Arc::new(AtomicBool::new(false));
        let warmed = Arc::new(AtomicU64::new(0));
        let (flag, count) = (stop.clone(), warmed.clone());
        let handle = std::thread::Builder::new()
            .name("keep-warm".into())
            .spawn(move || {
                let mut seen = traffic.load(Ordering::Relaxed);
                while !flag.load(Ordering::Relaxed) {
                    std::thread::sleep(period);
                    if idle_since_last_look(&mut seen, traffic.load(Ordering::Relaxed)) {
                        w.warm();
                        count.store(w.sent(), Ordering::Relaxed);
                    }
                }
                w.sent()
            })?;
        Ok(Self {
            stop,
            warmed,
            handle: Some(handle),
        })
    }

    /// Warm-ups sent so far (while running).
    pub fn warmed(&self) -> u64 {
        self.warmed.load(Ordering::Relaxed)
    }

    /// Stop the thread; the number of warm-ups it sent.
    pub fn stop(mut self) -> u64 {
        self.halt()
    }

    fn halt(&mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.take().and_then(|h| h.join().ok()).unwrap_or(0)
    }
}

impl Drop for KeepWarm {
    fn drop(&mut self) {
        self.halt();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_warm_up_comes_back_and_nothing_accumulates() {
        let mut w = PathWarmer::new().unwrap();
        for _ in 0..1000 {
            w.warm();
        }
        assert_eq!(w.sent(), 1000);
        let mut b = [0u8; 8];
        assert!(w.sock.recv(&mut b).is_err(), "the socket is drained");
        w.warm_if_idle();
        assert_eq!(w.sent(), 1000, "warmed just now: not again");
    }

    /// The thread warms an idle path: observed as its count reaching 3 (no time budget to
    /// race; the 10 s limit only turns a hang into a failure).
    #[test]
    fn keep_warm_warms_an_idle_path() {
        let traffic = Arc::new(AtomicU64::new(0));
        let idle = KeepWarm::spawn(IDLE, traffic.clone()).unwrap();
        let t0 = Instant::now();
        while idle.warmed() < 3 {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "no 3 warm-ups in 10 s"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(idle.stop() >= 3);
    }

    /// The decision at each look: warm only when the traffic count has not moved since the
    /// previous look. (Deterministic: a thread bumping the count every few ms races the
    /// look's clock on a host that stalls threads for tens of ms.)
    #[test]
    fn keep_warm_leaves_a_busy_path_alone() {
        let mut seen = 0;
        let looks = [1, 5, 9, 9, 9, 12, 13, 13];
        let warmed: Vec<bool> = looks
            .iter()
            .map(|&t| idle_since_last_look(&mut seen, t))
            .collect();
        assert_eq!(
            warmed,
            [false, false, false, true, true, false, false, true]
        );
        assert_eq!(seen, 13);
    }
}
