//! `ispace-shell`: the thin I/O edge shared by the `plant`, `controller`, `netem-proxy` and
//! `ispace` binaries. It holds what the I/O-free `common` core must not: the wall clock,
//! shutdown signals, tracing setup, reading path and robot files, and the exit-code policy
//! (bad configuration: one error line on stderr and exit code 2; a run that missed its goal:
//! exit code 3, [`outcome`]).

pub mod cli;
pub mod clock;
pub mod exit;
pub mod load;
pub mod mmsg;
pub mod out;
pub mod outcome;
pub mod pm_qos;
pub mod rt_budget;
pub mod sanity;
pub mod sched;
pub mod signal;
pub mod warm;

pub use clock::Clock;
pub use exit::{init_tracing, ConfigError};
