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
    /// What the plant does with a reply: the compensator's choice
    /// (`crate::middleware::Compensator::plant_mode`).
    pub mode: PlantMode,
    /// When the plant samples: after each answer (stop-and-wait) or every period.
    pub loop_mode: LoopMode,
    /// Shared key: authenticate every packet (see [`proto::auth`]); `None` = plain.
    pub key: Option<std::sync::Arc<proto::auth::Key>>,
}

/// What the plant does with each reply it accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantMode {
    /// Apply the reply's command on arrival (a reference packet's command, its plan
    /// ignored).
    Apply,
    /// Playout buffer (`playout`, docs/ARENA.md): apply each command `delay` seconds after
    /// the sample it answers; one that arrives later is applied on arrival.
    Hold { delay: f64 },
    /// Reference streaming (`stream`, docs/PROTOCOL.md §19): track each reference packet's
    /// plan locally at every tick.
    TrackPlans,
}

/// When the plant sends a sample (docs/PROTOCOL.md, "The loop").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopMode {
    /// Event-driven: a sample at the first tick after the last one was answered (or its
    /// resend timeout passed); one command in flight. The gain scheduler's analysis
    /// (the dissertation's Chapter IV) assumes this loop.
    StopAndWait,
    /// Time-driven: a sample at every tick, every sample answered, several commands in
    /// flight; the newest by its echoed sample applies, an older one is dropped
    /// (`superseded`). No resends. The default: the loop of the dissertation's Set A
    /// simulation (Chapter V, Table 5; docs/RESULTS.md, "Which loop is the dissertation's").
    #[default]
    Periodic,
}

impl LoopMode {
    pub fn as_str(self) -> &'static str {
        match self {
            LoopMode::StopAndWait => "stop-and-wait",
            LoopMode::Periodic => "periodic",
        }
    }
}

impl std::fmt::Display for LoopMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for LoopMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "stop-and-wait" | "stop_and_wait" | "saw" => Ok(LoopMode::StopAndWait),
            "periodic" | "time-driven" => Ok(LoopMode::Periodic),
            _ => Err(format!(
                "unknown loop `{s}` (known: stop-and-wait, periodic)"
            )),
        }
    }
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
            mode: PlantMode::Apply,
            loop_mode: LoopMode::StopAndWait,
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
