//! `common`: the iSpace loop's core, without I/O.
//!
//! Everything here is a plain type or function: the UGV model ([`ugv`]), paths ([`path`]),
//! path trackers ([`tracker`]), costs ([`cost`]), the Gain Scheduler Middleware ([`gsm`])
//! and the controller's middleware seam with every compensator behind it ([`middleware`]),
//! RTT models and the delay-link scheduler ([`rtt`]), the wire contract (the `proto` crate,
//! re-exported as [`wire`], [`auth`], [`cookie`], [`drops`] and [`geom`]) and the
//! session state machines of the plant ([`plant_core`]: its protocol session over a robot
//! trait, the simulated UGV behind it) and the controller ([`controller_core`]), the
//! proxy's decisions ([`proxy_core`], which is also the network of the virtual-time
//! simulator [`sim`]) and the scenario that configures them all ([`scenario`]). Nothing
//! reads a clock or touches a socket: time is passed in as `now` (seconds, `f64`, on the
//! caller's clock) and randomness as explicit seeds, so the same cores run under the wall
//! clock (the binaries) and under a virtual clock (tests and the simulator).
//!
//! State machines follow one convention: inputs are `handle_*(now, ...)`, outputs are
//! `poll_*()`; after any `handle_*` call the caller drains every `poll_transmit` and then
//! asks `poll_timeout` for the next instant it must call `handle_timeout`.

pub mod analysis;
pub mod baseline;
pub mod controller_core;
pub mod cost;
pub mod decimal;
#[cfg(test)]
mod fixtures;
pub mod gsm;
#[cfg(test)]
mod keyed_tests;
pub mod middleware;
pub mod path;
pub mod plant_core;
pub mod proxy_core;
pub mod rate;
pub mod reservoir;
pub mod ros_msgs;
pub mod rtt;
pub mod scenario;
pub mod sim;
pub mod stats;
pub mod tracker;
pub mod ugv;
