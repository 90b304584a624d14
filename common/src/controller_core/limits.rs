//! Bounds on what one session and one source address may take of the controller
//! (docs/RELIABILITY.md, "Under attack"): a handling-time budget per session, a cap on the
//! sessions of one source and a rate limit on the datagrams a source sends outside its
//! sessions. The core reads no clock: the handling time is measured by the caller and
//! handed in ([`super::ControllerCore::charge`]).

/// The controller's limits per session and per source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Handling time (s) a session may take per second, and at most at once: a session
    /// whose decisions cost more has its samples dropped (`cpu_budget`) until its
    /// allowance has refilled (so it is answered at the rate its budget pays for).
    pub cpu_budget: f64,
    /// Most unkeyed sessions of one source (an IPv4 address, an IPv6 /64, with
    /// [`super::ControllerCore::set_source_of`]); a new plant of a source at the cap is
    /// dropped (`source_session_cap`).
    pub max_sessions_per_source: usize,
    /// Datagrams a second (and at most at once) a source may send that would open a
    /// session, start an epoch or move a session (first contacts, new plant ids, cookie
    /// requests); beyond it they are dropped (`source_rate`). A session's own samples
    /// are not counted.
    pub source_rate: f64,
}

/// Defaults far above what a legitimate plant takes: the most expensive middleware
/// (`stream`) at the RTT ceiling costs about 1.3 ms a sample on the reference VM, 0.13 s
/// a second at T = 10 ms; a plant opens one session per run.
impl Default for Limits {
    fn default() -> Self {
        Self {
            cpu_budget: 0.25,
            max_sessions_per_source: 1024,
            source_rate: 1000.0,
        }
    }
}
