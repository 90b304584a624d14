//! The kernel's real-time throttling, kept clear of. A `SCHED_FIFO` thread that runs more
//! than `kernel.sched_rt_runtime_us` of each `kernel.sched_rt_period_us` (950 ms of every
//! second by default) is stopped for the rest of that period, about 50 ms, with every
//! datagram it holds. A thread that spins before its deadlines reaches that share as soon
//! as its deadlines come closer together than its spin margin (the proxy's datapath at
//! 50 k datagrams/s: release errors of 40-50 ms once a second, docs/PERFORMANCE.md, "Real-
//! time throttling").
//!
//! [`RtBudget`] is the estimator: it is shown the thread's CPU time and the clock
//! ([`RtBudget::handle_cpu`]; it reads neither) and says whether the thread may spin
//! ([`RtBudget::poll_spin`]): not while its CPU time over the last period is above
//! [`SHARE_OF_ALLOWANCE`] of what the kernel allows, and again once it is a tenth below.
//! Without spinning the thread sleeps to each deadline itself, which costs it the timer's
//! wake-up (microseconds) instead of the throttled tens of milliseconds.

use std::collections::VecDeque;

/// Of the kernel's allowance, the share of CPU over a period beyond which spinning stops.
pub const SHARE_OF_ALLOWANCE: f64 = 0.85;

/// How often the estimator wants the CPU time (s).
pub const SLICE_S: f64 = 0.02;

/// Whether a real-time thread may spin, from its recent CPU time.
#[derive(Debug, Clone)]
pub struct RtBudget {
    /// CPU seconds per second beyond which spinning stops; `None`: never (throttling off,
    /// or an ordinary thread, which the kernel does not throttle).
    limit: Option<f64>,
    /// The period over which the kernel counts (s).
    period_s: f64,
    /// `(now, cpu)` samples over the last period, oldest first.
    samples: VecDeque<(f64, f64)>,
    spin: bool,
    /// Seconds with spinning stopped, and when it last stopped (while it is).
    off_s: f64,
    off_since: Option<f64>,
}

impl RtBudget {
    /// A budget for a thread whose real-time share the kernel caps at `allowance` of each
    /// `period_s` ([`RtBudget::kernel_allowance`]); `None`: no cap, always spin.
    pub fn new(allowance: Option<(f64, f64)>) -> Self {
        let (limit, period_s) = match allowance {
            Some((share, period)) => (Some(share * SHARE_OF_ALLOWANCE), period),
            None => (None, 1.0),
        };
        Self {
            limit,
            period_s,
            samples: VecDeque::new(),
            spin: true,
            off_s: 0.0,
            off_since: None,
        }
    }

    /// The share of each period and the period (s) this kernel lets a real-time thread
    /// run, from `sched_rt_runtime_us` and `sched_rt_period_us`; `None` when throttling is
    /// off (a runtime of -1) or the values are unreadable.
    pub fn allowance_of(runtime_us: i64, period_us: i64) -> Option<(f64, f64)> {
        (runtime_us >= 0 && period_us > 0).then(|| {
            (
                runtime_us as f64 / period_us as f64,
                period_us as f64 * 1e-6,
            )
        })
    }

    /// [`RtBudget::allowance_of`] the values in `/proc/sys/kernel`.
    pub fn kernel_allowance() -> Option<(f64, f64)> {
        let read = |name: &str| -> Option<i64> {
            std::fs::read_to_string(format!("/proc/sys/kernel/{name}"))
                .ok()?
                .trim()
                .parse()
                .ok()
        };
        Self::allowance_of(read("sched_rt_runtime_us")?, read("sched_rt_period_us")?)
    }

    /// Whether the kernel caps the thread at all: if not, the estimator wants no sample and
    /// the thread always spins (the caller need not read a clock for it).
    pub fn is_active(&self) -> bool {
        self.limit.is_some()
    }

    /// Whether the estimator wants a sample at `now` (s): [`SLICE_S`] after the last.
    pub fn wants_sample(&self, now: f64) -> bool {
        self.limit.is_some() && self.samples.back().is_none_or(|&(t, _)| now - t >= SLICE_S)
    }

    /// The thread had used `cpu_s` of CPU (s, its own clock) at `now` (s, any monotonic
    /// clock).
    pub fn handle_cpu(&mut self, now: f64, cpu_s: f64) {
        let Some(limit) = self.limit else {
            return;
        };
        self.samples.push_back((now, cpu_s));
        // Keep the newest sample at least a period old: it starts the span measured.
        while self.samples.len() > 2 && now - self.samples[1].0 >= self.period_s {
            self.samples.pop_front();
        }
        let Some(&(t0, c0)) = self.samples.front() else {
            return;
        };
        let span = now - t0;
        if span < SLICE_S {
            return;
        }
        let share = (cpu_s - c0) / span;
        let spin = match self.spin {
            true => share <= limit,
            false => share < limit - 0.1,
        };
        match (self.spin, spin) {
            (true, false) => self.off_since = Some(now),
            (false, true) => {
                self.off_s += self.off_since.take().map_or(0.0, |t| now - t);
            }
            _ => {}
        }
        self.spin = spin;
    }

    /// Whether the thread may spin now.
    pub fn poll_spin(&self) -> bool {
        self.spin
    }

    /// Seconds with spinning stopped, up to `now`.
    pub fn spin_off_s(&self, now: f64) -> f64 {
        self.off_s + self.off_since.map_or(0.0, |t| now - t)
    }
}

/// Show `budget` the calling thread's CPU time when it wants a sample, the clock read
/// (`now`, s) only then: what a thread that spins calls once per loop.
pub fn sample(budget: &mut RtBudget, now: impl FnOnce() -> f64) {
    if budget.is_active() {
        let now = now();
        if budget.wants_sample(now) {
            budget.handle_cpu(now, thread_cpu_s());
        }
    }
}

/// The calling thread's CPU time (s), `CLOCK_THREAD_CPUTIME_ID`; 0 if unreadable.
pub fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec, which `ts` is.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0.0;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A thread busy `busy` of every second for `secs`, sampled every slice.
    fn run(b: &mut RtBudget, from: f64, secs: f64, busy: f64, cpu: &mut f64) -> Vec<bool> {
        let mut out = Vec::new();
        let mut t = from;
        while t < from + secs {
            t += SLICE_S;
            *cpu += busy * SLICE_S;
            if b.wants_sample(t) {
                b.handle_cpu(t, *cpu);
            }
            out.push(b.poll_spin());
        }
        out
    }

    #[test]
    fn spinning_stops_near_the_allowance_and_comes_back_below_it() {
        let mut b = RtBudget::new(RtBudget::allowance_of(950_000, 1_000_000));
        let mut cpu = 0.0;
        // Half busy: spins throughout.
        assert!(run(&mut b, 0.0, 2.0, 0.5, &mut cpu).iter().all(|&s| s));
        // Fully busy (spinning to every deadline): stops within the period, long before
        // the kernel's 95 %.
        let busy = run(&mut b, 2.0, 2.0, 1.0, &mut cpu);
        assert!(!*busy.last().unwrap());
        let first_off = busy.iter().position(|&s| !s).unwrap();
        assert!(first_off as f64 * SLICE_S < 1.0, "{first_off}");
        // At 0.78 (just inside the limit of 0.8075, not below its hysteresis): stays off.
        assert!(!run(&mut b, 4.0, 2.0, 0.78, &mut cpu).last().unwrap());
        // Back at half: spins again, and the time off was counted.
        assert!(run(&mut b, 6.0, 2.0, 0.5, &mut cpu).last().unwrap());
        let off = b.spin_off_s(8.0);
        assert!(off > 2.0 && off < 5.0, "{off}");
    }

    #[test]
    fn no_throttling_means_always_spin() {
        assert_eq!(RtBudget::allowance_of(-1, 1_000_000), None);
        let mut b = RtBudget::new(None);
        let mut cpu = 0.0;
        assert!(run(&mut b, 0.0, 3.0, 1.0, &mut cpu).iter().all(|&s| s));
        assert!(!b.is_active() && !b.wants_sample(1.0));
        assert_eq!(b.spin_off_s(3.0), 0.0);
    }

    #[test]
    fn the_thread_clock_advances_with_work() {
        let a = thread_cpu_s();
        let mut x = 0u64;
        for i in 0..5_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        assert!(thread_cpu_s() > a);
    }
}
