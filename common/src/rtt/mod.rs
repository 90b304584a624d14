//! RTT models (iSpace histogram, histogram CSV, trace, constant; docs/PROXY.md, "RTT
//! models", after the dissertation's Chapter V), the uplink/downlink split policy, the
//! impairments and the delay-link scheduler that [`crate::proxy_core`] puts together for
//! the proxy and the simulator. All seeded; nothing reads a clock or a file: text comes in
//! as `&str`, time as `now: f64` seconds on the caller's clock, randomness as a `u64` seed.
//!
//! Units: every time, delay and RTT is in seconds (`f64`). A *delay* is what is added to
//! one datagram in one direction; an *RTT* is the sum of the uplink (plant -> controller)
//! and downlink (controller -> plant) delays of one request/reply pair.
//!
//! Layout:
//! * [`histogram`]: piecewise-uniform law ([`Histogram`]), its CSV format and exact stats.
//! * [`ispace`]: the builtin reconstruction of the measured iSpace RTT law.
//! * [`normal`]: the standard normal CDF used by the reconstruction.
//! * [`trace`]: RTT traces (one value per line), replayed in order with wrap-around.
//! * [`timed`]: time-indexed traces (`t_s rtt_s` per line): the RTT at each send instant.
//! * [`ping`]: `ping -D` output read as a time-indexed trace.
//! * [`regimes`]: the builtin regime-switching law with outages.
//! * [`spec`]: CLI strings (`builtin:ispace`, `hist:FILE`, ...) -> [`RttSpec`].
//! * [`model`]: [`RttModel`], the seeded RTT source built from a spec.
//! * [`split`]: [`SplitPolicy`], how an RTT is shared between the two directions.
//! * [`dir`]: [`Dir`], up or down.
//! * [`drops`]: [`DropReason`] and [`NetworkDrops`], the network's drops by reason.
//! * [`link`]: [`Link`], the release-time scheduler with bounded capacity.
//! * [`pairing`]: [`RttPairing`], per-flow pairing of uplink and downlink shares.
//! * [`impair`]: [`Impairments`], loss, bursty loss, rate limit, FIFO, duplication, corruption.
//! * [`netem`]: export to an iproute2 `netem` distribution table.

pub mod dir;
pub mod drops;
pub mod error;
pub mod histogram;
pub mod impair;
pub mod ispace;
pub mod link;
pub mod model;
pub mod netem;
pub mod normal;
pub mod pairing;
pub mod ping;
pub mod regimes;
pub mod spec;
pub mod split;
mod text;
pub mod timed;
pub mod trace;

pub use dir::Dir;
pub use drops::{DropReason, NetworkDrops};
pub use error::RttError;
pub use histogram::{Bin, HistStats, Histogram};
pub use impair::{DirImpairments, Gilbert, ImpairCounts, ImpairmentError, Impairments, RateLimit};
pub use ispace::{fit_truncated_lognormal, TruncLognormal, ISPACE_LOGNORMAL};
pub use link::{Link, Released};
pub use model::RttModel;
pub use netem::{netem_dist, netem_dist_from_samples, netem_table, NetemDist};
pub use pairing::{AppliedDelay, RttPairing};
pub use spec::{parse_seconds, RttSpec};
pub use split::SplitPolicy;
pub use timed::{TimedPoint, TimedTrace};
pub use trace::Trace;

/// Largest RTT or delay accepted from any input (seconds). Anything larger is treated as a
/// typo (e.g. milliseconds written as seconds) and rejected.
pub const MAX_RTT_S: f64 = 3600.0;
