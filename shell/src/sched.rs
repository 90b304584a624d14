//! Real-time scheduling of the threads on a loop's critical path: optional `SCHED_FIFO`
//! priority and a 1 ns timer slack (so `epoll_wait` timeouts are not rounded up by the
//! default 50 us slack).
//!
//! Why: an ordinary (CFS/EEVDF) thread woken by a datagram does not preempt the ordinary
//! thread already running on its CPU; it waits for that thread's slice (measured with
//! ftrace on this 2-core guest, docs/PERFORMANCE.md: the controller's wake-up waited
//! behind a plant fleet's worker p90 220 us). A `SCHED_FIFO` thread runs at once.

/// `SCHED_FIFO` priority of the proxy's datapath thread. Low on the real-time scale: it
/// only has to beat ordinary (CFS) processes. The thread sleeps in `epoll_wait` except
/// while it has work or a release is due within the spin margin (and spins not at all near
/// the kernel's real-time allowance, [`crate::rt_budget`]), so it holds at most one of the
/// machine's cores.
pub const PROXY_PRIORITY: i32 = 10;

/// `SCHED_FIFO` priority of the controller's I/O thread when asked for (`controller
/// --realtime`): below the proxy's, whose release instants are the injected delay itself.
/// It spins only in its poll window after a batch, and not near the kernel's real-time
/// allowance ([`crate::rt_budget`]), so it takes little more CPU than its work; but under
/// overload that work is a whole core the other processes lose.
pub const CONTROLLER_PRIORITY: i32 = 5;

/// Put the calling thread in `SCHED_FIFO` at `priority` (1..=99); false if refused (e.g.
/// without `CAP_SYS_NICE` / an `RLIMIT_RTPRIO` allowance).
pub fn try_set_realtime(priority: i32) -> bool {
    // SAFETY: plain libc calls on the current thread with a valid, initialised param.
    let rc = unsafe {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param)
    };
    rc == 0
}

/// Set the calling thread's timer slack to 1 ns (best effort).
pub fn tight_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes one unsigned long argument; it only affects the
    // calling thread.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
}
