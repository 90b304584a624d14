//! Keep the CPUs out of deep idle states while a real-time process runs, through Linux's
//! PM QoS interface `/dev/cpu_dma_latency` (what `cyclictest` and tuned's
//! `latency-performance` profile use). Writing a latency bound (µs, a native-endian `i32`)
//! registers a request that lasts while the file stays open; the kernel honours the
//! smallest request of all processes. With 0, an idle CPU polls instead of halting, so a
//! datagram's wake-up costs a few µs rather than the 30-100 µs a halted vCPU needs here
//! (docs/PERFORMANCE.md). The price: idle CPUs stay busy polling while the request is held.

use std::fs::File;
use std::io::{self, Write};

/// The device that takes PM QoS CPU latency requests.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// A held request; dropping it (or exiting) withdraws it.
#[derive(Debug)]
pub struct CpuLatency {
    _file: File,
    /// The bound asked for (µs).
    pub max_us: i32,
}

/// Ask the kernel to keep every CPU's wake-up latency at or under `max_us` µs. Needs write
/// access to [`DEVICE`] (root, usually).
pub fn request(max_us: i32) -> io::Result<CpuLatency> {
    let mut f = File::options().write(true).open(DEVICE)?;
    f.write_all(&max_us.to_ne_bytes())?;
    Ok(CpuLatency { _file: f, max_us })
}

/// [`request`] for a binary's start-up: `None` if `off`; a refusal is logged at info level
/// and the process goes on without it.
pub fn hold_unless(off: bool, who: &str) -> Option<CpuLatency> {
    if off {
        return None;
    }
    match request(0) {
        Ok(g) => {
            tracing::debug!("{who}: CPU idle latency held at 0 us ({DEVICE})");
            Some(g)
        }
        Err(e) => {
            tracing::info!(
                "{who}: cannot hold {DEVICE} ({e}); CPUs may sleep deeply between packets"
            );
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_asks_nothing_and_a_refusal_is_not_an_error() {
        assert!(hold_unless(true, "test").is_none());
        // Root or not, this must not panic; when it succeeds the bound is what we asked.
        match hold_unless(false, "test") {
            Some(g) => assert_eq!(g.max_us, 0),
            // The hold itself was not tried: loud, and a failure under CI (`.ci/run` runs
            // as root, where the device is writable), as `skip_or_fail` in tests/support.
            None => {
                let why = format!("{DEVICE} refused (not root?): the held bound is unchecked");
                assert!(
                    std::env::var_os("CI").is_none(),
                    "SKIP is a failure under CI: {why}"
                );
                eprintln!("SKIPPED (not run, not passed): {why}");
            }
        }
    }
}
