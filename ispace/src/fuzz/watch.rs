//! The process under fuzzing, watched from outside: whether it still runs and its
//! resident memory (`/proc/PID/status`), and the report it writes when it stops.

use super::RSS_GROWTH_MAX_KB;
use serde::Serialize;
use std::path::Path;
use std::time::{Duration, Instant};

/// Resident memory of `pid` (kB), `None` once it is gone or a zombie.
pub fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let state = s.lines().find_map(|l| l.strip_prefix("State:"))?.trim();
    if state.starts_with('Z') || state.starts_with('X') {
        return None;
    }
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}

/// Resident memory over the run (kB): before the fuzzing, after its warm-up (the first
/// [`WARM_UP`] of the datagrams: tables and buffers reach their working size), the
/// largest seen and at the end.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Rss {
    pub pid: u32,
    pub start_kb: u64,
    pub warm_kb: u64,
    pub max_kb: u64,
    pub end_kb: u64,
    /// `end_kb - warm_kb` (negative: it shrank).
    pub growth_kb: i64,
    /// The process was gone (exited, or a zombie) at some look.
    pub exited: bool,
}

/// The fraction of the datagrams after which the memory is taken as warm.
pub const WARM_UP: f64 = 0.02;

impl Rss {
    pub fn new(pid: u32) -> Self {
        let kb = rss_kb(pid);
        Self {
            pid,
            start_kb: kb.unwrap_or(0),
            warm_kb: kb.unwrap_or(0),
            max_kb: kb.unwrap_or(0),
            end_kb: kb.unwrap_or(0),
            growth_kb: 0,
            exited: kb.is_none(),
        }
    }

    /// Look now; `warm`: this look is the end of the warm-up.
    pub fn look(&mut self, warm: bool) {
        match rss_kb(self.pid) {
            Some(kb) => {
                self.max_kb = self.max_kb.max(kb);
                self.end_kb = kb;
                if warm {
                    self.warm_kb = kb;
                }
                self.growth_kb = self.end_kb as i64 - self.warm_kb as i64;
            }
            None => self.exited = true,
        }
    }
}

/// The target's memory through a fuzzing campaign of `datagrams` mutants: its baseline at
/// the end of the warm-up ([`WARM_UP`]), a look every 64 rounds, and the last look after.
pub struct Watch {
    rss: Option<Rss>,
    warm_at: u64,
    warm: bool,
}

impl Watch {
    /// Watch `pid` (nothing without one).
    pub fn new(pid: Option<u32>, datagrams: u64) -> Self {
        Self {
            rss: pid.map(Rss::new),
            warm_at: (datagrams as f64 * WARM_UP) as u64,
            warm: false,
        }
    }

    /// After round `round`, with `mutants` sent so far: the failure when the process exited.
    pub fn round(&mut self, round: u64, mutants: u64) -> Result<(), String> {
        let Some(r) = self.rss.as_mut() else {
            return Ok(());
        };
        if !self.warm && mutants >= self.warm_at {
            self.warm = true;
            r.look(true);
        } else if round.is_multiple_of(64) {
            r.look(false);
        }
        if r.exited {
            return Err(format!("pid {} exited during the fuzzing", r.pid));
        }
        Ok(())
    }

    /// The last look, after the fuzzing: the figures, and the failure when the process
    /// exited or grew [`RSS_GROWTH_MAX_KB`] or more after the warm-up.
    pub fn finish(mut self) -> (Option<Rss>, Option<String>) {
        let failure = self.rss.as_mut().and_then(|r| {
            r.look(false);
            if r.exited {
                Some(format!("pid {} exited", r.pid))
            } else if r.growth_kb >= RSS_GROWTH_MAX_KB {
                Some(format!(
                    "RSS grew {} kB after the warm-up (at most {RSS_GROWTH_MAX_KB})",
                    r.growth_kb
                ))
            } else {
                None
            }
        });
        (self.rss, failure)
    }
}

/// Ask `pid` to stop (SIGTERM) and wait up to `wait` for it to go.
pub fn stop(pid: u32, wait: Duration) -> bool {
    // SAFETY: kill(2) with a plain signal number has no memory effects.
    unsafe {
        libc::kill(pid as i32, libc::SIGTERM);
    }
    gone(pid, wait)
}

/// Wait up to `wait` for `pid` to be gone (exited; a zombie counts as gone).
pub fn gone(pid: u32, wait: Duration) -> bool {
    let end = Instant::now() + wait;
    while Instant::now() < end {
        if rss_kb(pid).is_none() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    rss_kb(pid).is_none()
}

/// The JSON `path` holds once its writer has written it whole (`{}` or nothing is a file
/// created at the start and not yet written), waiting up to `wait`.
pub fn read_report(path: &Path, wait: Duration) -> Option<serde_json::Value> {
    let end = Instant::now() + wait;
    loop {
        if let Ok(t) = std::fs::read_to_string(path) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) {
                if v.as_object().is_some_and(|o| !o.is_empty()) {
                    return Some(v);
                }
            }
        }
        if Instant::now() >= end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Datagrams the kernel dropped at the UDP socket bound to `port` (its receive buffer
/// full), from `/proc/net/udp` and `/proc/net/udp6` (the last column); `None` when no
/// such socket is open.
pub fn kernel_drops(port: u16) -> Option<u64> {
    let hex = format!(":{port:04X}");
    ["/proc/net/udp", "/proc/net/udp6"].iter().find_map(|f| {
        let t = std::fs::read_to_string(f).ok()?;
        t.lines().skip(1).find_map(|l| {
            let mut cols = l.split_whitespace();
            let local = cols.nth(1)?;
            if !local.ends_with(&hex) {
                return None;
            }
            l.split_whitespace().last()?.parse().ok()
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A socket's drops are read by its port: a full receive buffer counts.
    #[test]
    fn kernel_drops_of_a_full_socket() {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = s.local_addr().unwrap().port();
        assert_eq!(kernel_drops(port), Some(0));
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        for _ in 0..5_000 {
            let _ = tx.send_to(&[0u8; 64], s.local_addr().unwrap());
        }
        assert!(kernel_drops(port).unwrap() > 0);
    }
}
