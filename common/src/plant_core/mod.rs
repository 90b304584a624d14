//! The plant without I/O: a protocol session ([`PlantSession`]) over a [`Robot`].
//!
//! The session owns the protocol: the sampling schedule, stop-and-wait with resend, the
//! command watchdog, the trajectory rows, the costs and the summary. The robot owns motion
//! and measurement behind a small trait ([`robot`]); the simulated UGV of docs/UGV.md is
//! one implementation ([`SimulatedUgv`]), and [`PlantCore`] is the session over it.
//!
//! No I/O and no clock: the caller passes `now` (seconds on the plant's clock, starting at
//! 0 and non-decreasing). Call order, in a loop:
//!
//! 1. `handle_datagram(now, bytes)` for every datagram that arrives (the command takes
//!    effect at `now`, the robot having been advanced to `now` under the old command);
//! 2. `handle_timeout(now)` whenever `now >= poll_timeout()`;
//! 3. after either, drain `poll_transmit()` (sensor packets to send) and `poll_row()`
//!    (trajectory rows); stop when `finished()` is `Some`;
//! 4. optionally, when nothing else is due, `handle_idle()`: the robot may prepare for the
//!    next tick. The simulated UGV presteps: it integrates a copy of itself to the next
//!    tick, which that tick then adopts instead of integrating, so the sample leaves sooner
//!    (the same trajectory; a command that lands first discards the copy). The
//!    virtual-clock simulator does not call it.
//!
//! Sampling (docs/PROTOCOL.md): ticks at `k T`. At a tick the plant logs the robot's state
//! and, if the command answering its last sample has arrived (or none was ever sent), takes
//! a new sample and sends it (stop-and-wait). If no answer arrives within the resend
//! timeout (RTO, derived from the measured RTTs like TCP's: [`RttEstimator`]), a fresh
//! sample is sent instead. A command is applied only if it answers a sample newer than the
//! one the held command answered, so stale and duplicated commands are never applied. The
//! watchdog stops the robot when no command has been applied for `watchdog` seconds; the
//! goal, the time limit, the controller's done flag and [`PlantSession::stop`] end the run
//! with the robot stopped.

mod config;
mod record;
pub mod robot;
mod rtt_estimator;
mod session;
mod simulated;

pub use config::{LoopMode, PlantConfig, PlantMode, DEFAULT_WEIGHTS};
pub use proto::wire::secs_to_ns;
pub use record::{
    Finish, FinishReason, PlantCounters, PlantSummary, TrajectoryRow, RTT_SAMPLE_KEPT,
};
pub use robot::Robot;
pub use rtt_estimator::RttEstimator;
pub use session::{PlantSession, SETTLE_MAX};
pub use simulated::SimulatedUgv;

/// The session over the simulated UGV ([`PlantCore::new`] builds one).
pub type PlantCore = PlantSession<SimulatedUgv>;

#[cfg(test)]
mod plan_tests;
#[cfg(test)]
mod seam_tests;
#[cfg(test)]
mod tests;
