//! RTT models (`docs/PROXY.md`: iSpace histogram, histogram CSV, trace, constant), the
//! uplink/downlink split policy, and the delay-link scheduler used by the proxy and the
//! simulator. All seeded; nothing reads a clock or a file: text comes in as `&str`, time
//! as `now: f64` seconds on the caller's clock, randomness as a `u64` seed.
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
//! * [`spec`]: CLI strings (`builtin:ispace`, `hist:FILE`, ...) -> [`RttSpec`].
//! * [`model`]: [`RttModel`], the seeded RTT source built from a spec.
//! * [`split`]: [`SplitPolicy`], how an RTT is shared between the two directions.
//! * [`link`]: [`Link`], the release-time scheduler with bounded capacity.
//! * [`impairer`]: [`Impairer`], per-flow pairing of uplink and downlink shares.
//! * [`impair`]: [`Impairments`], loss, bursty loss, rate limit, FIFO, duplication, corruption.
//! * [`netem`]: export to an iproute2 `netem` distribution table.

pub mod error;
pub mod histogram;
pub mod impair;
pub mod impairer;
pub mod ispace;
pub mod link;
pub mod model;
pub mod netem;
pub mod normal;
pub mod spec;
pub mod split;
mod text;
pub mod trace;

pub use error::RttError;
pub use histogram::{Bin, HistStats, Histogram};
pub use impair::{DirImpairments, Gilbert, ImpairCounts, Impairments, RateLimit};
pub use impairer::{AppliedDelay, Impairer};
pub use ispace::{fit_truncated_lognormal, TruncLognormal, ISPACE_LOGNORMAL};
pub use link::{Dir, DropCounts, DropReason, Link, Released};
pub use model::RttModel;
pub use netem::{netem_dist, netem_dist_from_samples, netem_table, NetemDist};
pub use spec::{parse_seconds, RttSpec};
pub use split::SplitPolicy;
pub use trace::Trace;

/// Largest RTT or delay accepted from any input (seconds). Anything larger is treated as a
/// typo (e.g. milliseconds written as seconds) and rejected.
pub const MAX_RTT_S: f64 = 3600.0;
