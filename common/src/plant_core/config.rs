//! The plant session's configuration ([`PlantConfig`]) and the default weights of `J`.

use crate::cost::CostWeights;

/// Plant configuration.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    pub plant_id: u32,
    /// Session epoch; a restarted plant must pick a new one.
    pub epoch: u64,
    /// Sampling period `T` (s).
    pub period: f64,
    /// Stop the robot when no command has been applied for this long (s).
    pub watchdog: f64,
    /// Resend timeout before any RTT was measured (s; `plant --resend-initial`, default
    /// 1 s as RFC 6298's initial RTO: longer than any RTT of the builtin law plus the
    /// +0.35 s case, so the first sample is not resent needlessly), and the bounds of the
    /// RTT-derived timeout (s); see [`super::RttEstimator`].
    pub rto_initial: f64,
    pub rto_min: f64,
    pub rto_max: f64,
    /// Arrival radius at the path's end (m), see [`crate::path::Path::at_goal`].
    pub goal_radius: f64,
    /// Give up after this much time (s).
    pub max_time: f64,
    /// Camera noise seed of the simulated robot ([`super::PlantCore::new`]); `None` =
    /// noiseless measurements.
    pub noise_seed: Option<u64>,
    /// Cost weights for `J`.
    pub weights: CostWeights,
    /// Playout buffer (`playout` middleware, docs/ARENA.md): hold each command until this
    /// long (s) after the sample it answers; a later command is applied on arrival.
    /// `None` = apply every command on arrival.
    pub hold: Option<f64>,
    /// Reference streaming (`stream` middleware, docs/PROTOCOL.md §19): track each
    /// reference packet's plan locally at every tick. Off, a reference packet is applied as
    /// the control packet it contains. Not combined with `hold`.
    pub track_plans: bool,
    /// Shared key: authenticate every packet (see [`crate::auth`]); `None` = plain.
    pub key: Option<std::sync::Arc<crate::auth::Key>>,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            plant_id: 1,
            epoch: 1,
            period: 0.010,
            watchdog: 1.0,
            rto_initial: 1.0,
            rto_min: 0.05,
            rto_max: 1.0,
            goal_radius: 0.05,
            max_time: 300.0,
            noise_seed: None,
            weights: DEFAULT_WEIGHTS,
            hold: None,
            track_plans: false,
            key: None,
        }
    }
}

/// Weights of `J` normalised, as in the dissertation, so that the no-delay, no-middleware
/// run of the builtin `ispace` path scores `J = 1` in equal halves: `w1 = 0.5 / J1_0`,
/// `w2 = 0.5 / J2_0`, with `J1_0 = 0.035074 m s` and `J2_0 = 18.27 s` from the
/// deterministic virtual-time run (`common::sim`, zero network delay, T = 10 ms). A unit
/// test re-derives them from that run. (The dissertation's own path gave 8.8652, 0.0272.)
pub const DEFAULT_WEIGHTS: CostWeights = CostWeights {
    w1: 14.2555,
    w2: 0.027367,
};
