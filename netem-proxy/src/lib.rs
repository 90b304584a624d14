//! `netem-proxy`: a UDP proxy between the plant (its clients, "downstream") and the
//! controller ("upstream") that delays every datagram by a share of an RTT drawn from a
//! seeded [`common::rtt::RttModel`] (`docs/PROXY.md`).
//!
//! * [`config`]: [`ProxyConfig`] and [`ProxyError`] (exit code 2 for bad configuration).
//! * [`proxy`]: [`run`] / [`prepare`] + [`run_prepared`], the async edge (waits for
//!   shutdown while the datapath thread forwards).
//! * [`datapath`]: the one thread that receives, schedules and releases every datagram
//!   (epoll + timerfd, `recvmmsg` / `sendmmsg`; sleep, then spin to the exact instant).
//! * [`core`]: the per-datagram decisions and counters of the datapath, no I/O.
//! * [`epoll`]: the Linux primitives it uses (batched UDP I/O is [`shell::mmsg`] and
//!   real-time scheduling [`shell::sched`], shared with the controller and the plant fleet).
//! * [`impair_args`]: the impairment flags (`--loss`, `--gilbert`, ...).
//! * [`flows`]: the bounded NAT-like flow table (one upstream socket per client).
//! * [`record`]: the `--record` CSV of applied delays.
//! * [`report`]: [`ProxyReport`], the JSON report.
//! * [`cli`]: the command line (`netem-proxy ...`, `export-netem-table`, `export-hist`).
//!
//! Direction `up` is client -> upstream (plant -> controller), `down` upstream -> client.
//! Times in reports are seconds since the proxy started.

pub mod cli;
pub mod config;
pub mod core;
pub mod datapath;
pub mod epoll;
pub mod flows;
pub mod impair_args;
pub mod proxy;
pub mod record;
pub mod report;

pub use config::{read_rtt_file, ProxyConfig, ProxyError};
pub use proxy::{prepare, run, run_prepared, Prepared};
pub use report::{DirCounts, ProxyReport};
