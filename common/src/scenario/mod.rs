//! [`Scenario`]: everything that defines a run, in one typed value.
//!
//! A scenario names the path and the robot, the plant's settings (sampling period, watchdog,
//! resend timeout, time limit, camera noise, cost weights), the controller's (tracker and
//! its parameters, middleware, GSM settings, sessions), the network's (RTT law, split, extra
//! delay, impairments per direction, queue) and the shared key file. Every default is
//! declared once, in the `Default` impls below; [`Scenario::validate`] checks every value
//! once; [`Scenario::from_toml`] / [`Scenario::to_toml`] read and write scenario files.
//!
//! A role's configuration is derived from the scenario, never rebuilt by hand: after
//! [`Resolved::new`] (the path, robot, key and RTT files read by the caller), use
//! [`Resolved::plant_config`] (with J's [`Weights`], `crate::baseline::weights`),
//! [`Resolved::controller_config`] and [`Resolved::network_config`]. So a setting shared by two roles (the path, the robot, the
//! goal radius, the key) cannot reach one and not the other. See docs/ARCHITECTURE.md.

mod resolve;
pub mod text;
mod weights;

/// The compensator a controller runs: a checked name in the registry
/// (`crate::middleware::registry`).
pub use crate::middleware::MiddlewareKind;
pub use crate::plant_core::LoopMode;
pub use resolve::{load_path, NetworkConfig, ReadFile, Resolved};
pub use weights::{Weights, WeightsSource};

use crate::cost::CostWeights;
use crate::gsm::{FpSource, GainTable};
use crate::rtt::{Dir, DirImpairments, RttSpec, SplitPolicy, MAX_RTT_S};
use crate::tracker::{PpParams, QcParams, VpParams};
use crate::ugv::UgvParams;
use serde::{Deserialize, Serialize};

mod error;
use error::setting;
pub use error::{flag_of, ScenarioError, FLAGS};

/// One run: path, robot, plant, controller, network and key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// Path to track and score against: a builtin name (`ispace`, `turn90`, `halfcircle`)
    /// or a path file (docs/PATHS.md). The plant starts at its start pose.
    pub path: String,
    /// Seed of the delay law and the impairments (and of the camera noise).
    pub seed: u64,
    /// Arrival radius at the end of the path (m): the plant's goal check and the
    /// controller's `FLAG_DONE`.
    pub goal_radius: f64,
    /// Shared key file: plant and controller authenticate every packet (docs/PROTOCOL.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key_file: Option<String>,
    /// The robot: `ana2`, a robot TOML file, or its parameters inline (docs/UGV.md).
    pub robot: RobotSource,
    pub plant: PlantSettings,
    pub controller: ControllerSettings,
    pub network: NetworkSettings,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            path: "ispace".into(),
            seed: 1,
            goal_radius: 0.05,
            key_file: None,
            robot: RobotSource::default(),
            plant: PlantSettings::default(),
            controller: ControllerSettings::default(),
            network: NetworkSettings::default(),
        }
    }
}

/// Where the robot's parameters come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RobotSource {
    /// `ana2` (the builtin Ana2) or the name of a robot TOML file.
    Named(String),
    /// The parameters themselves (missing ones are Ana2's).
    Params(UgvParams),
}

impl Default for RobotSource {
    fn default() -> Self {
        RobotSource::Named("ana2".into())
    }
}

impl RobotSource {
    /// The file to read, if the robot is neither builtin nor inline.
    pub fn file(&self) -> Option<&str> {
        match self {
            RobotSource::Named(n) if n != "ana2" && n != "builtin:ana2" => Some(n),
            _ => None,
        }
    }
}

/// The plant's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSettings {
    /// Sampling period T (s), in (0, 1].
    pub period: f64,
    /// Stop the robot when no command has been applied for this long (s).
    pub watchdog: f64,
    /// Resend timeout before any RTT is known (s); afterwards it is derived from the
    /// measured RTTs.
    pub resend_initial: f64,
    /// Give up after this long (s).
    pub max_time: f64,
    /// Add the iSpace camera noise to the measured pose (seeded by [`Scenario::seed`]).
    pub noise: bool,
    /// Cost weights of J (default: normalised on the path's own no-delay run; the builtin
    /// `ispace` path's are its published ones, `weights.rs`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weights: Option<CostWeights>,
    /// The loop: `stop-and-wait` (a sample only after the last one was answered or its
    /// resend timeout passed) or `periodic` (a sample every period, every sample
    /// answered, several commands in flight; docs/PROTOCOL.md).
    #[serde(rename = "loop")]
    pub loop_mode: LoopMode,
}

impl Default for PlantSettings {
    fn default() -> Self {
        Self {
            period: 0.010,
            watchdog: 1.0,
            resend_initial: 1.0,
            max_time: 300.0,
            noise: false,
            weights: None,
            loop_mode: LoopMode::default(),
        }
    }
}

/// Which path tracker the controller runs (docs/TRACKERS.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackerName {
    /// Quadratic Curve.
    Qc,
    /// Pure Pursuit.
    Pp,
    /// Vector Pursuit.
    Vp,
}

/// The tracker and the parameters of each tracker (only `kind`'s are used).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerSettings {
    pub kind: TrackerName,
    pub qc: QcParams,
    pub pp: PpParams,
    pub vp: VpParams,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        Self {
            kind: TrackerName::Qc,
            qc: QcParams::chapter5(),
            pp: PpParams {
                d0: 0.15,
                speed: 0.2,
            },
            vp: VpParams {
                d0: 0.15,
                speed: 0.2,
                k: VpParams::DEFAULT_K,
            },
        }
    }
}

/// The controller's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerSettings {
    pub middleware: MiddlewareKind,
    /// Gain table of the GS: `2d`, `bisection`, `kappa=K` or `tau=T`.
    #[serde(with = "text")]
    pub gain_table: GainTable,
    /// GS tolerance epsilon (m).
    pub epsilon: f64,
    /// Top speed K_max the GS schedules below (m/s).
    pub k_max: f64,
    /// NTE window (number of RTTs; default: the middleware's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nte_window: Option<usize>,
    /// FP velocity source: measured wheel speeds, the reference command (the
    /// dissertation's literal FP) or the full robot model (what `gsm+` always uses).
    pub fp_source: FpSource,
    /// Also schedule on the tightest path curvature reachable before the next command acts.
    pub gs_look_ahead: bool,
    /// The `playout` middleware's constant loop delay (s): the plant holds each command
    /// until this long after its sample (also `hold`'s command interval).
    pub playout_delay: f64,
    /// The `speed` middleware's distance per delay (m): `|v| <= speed_tolerance / tau_hat`
    /// (the arena tunes it per law).
    pub speed_tolerance: f64,
    /// Most plants served at once.
    pub max_sessions: usize,
    /// Forget a plant unheard-of for this long (s).
    pub session_idle: f64,
    /// Handling time a session may take per second (s); beyond it its samples are dropped
    /// as `cpu_budget` until the budget refills.
    pub cpu_budget: f64,
    /// Most sessions of one source address (an IPv6 /64) without a key.
    pub max_sessions_per_source: usize,
    /// Datagrams a second one source address may send outside its sessions (first
    /// contacts, new plant ids, cookie requests).
    pub source_rate: f64,
    pub tracker: TrackerSettings,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        Self {
            middleware: MiddlewareKind::GSM,
            gain_table: GainTable::TwoD,
            epsilon: crate::gsm::DEFAULT_EPSILON,
            k_max: crate::gsm::DEFAULT_K_MAX,
            nte_window: None,
            fp_source: FpSource::Measured,
            gs_look_ahead: false,
            playout_delay: crate::middleware::DEFAULT_PLAYOUT_DELAY,
            speed_tolerance: crate::middleware::speed::TOLERANCE,
            max_sessions: 4096,
            session_idle: 30.0,
            cpu_budget: crate::controller_core::Limits::default().cpu_budget,
            max_sessions_per_source: crate::controller_core::Limits::default()
                .max_sessions_per_source,
            source_rate: crate::controller_core::Limits::default().source_rate,
            tracker: TrackerSettings::default(),
        }
    }
}

/// The network between plant and controller (docs/PROXY.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkSettings {
    /// RTT law: `none`, `builtin:ispace`, `builtin:regimes`, `hist:FILE`, `trace:FILE`,
    /// `ping:FILE` or `const:SECONDS` (docs/PROXY.md, "RTT models").
    #[serde(with = "text")]
    pub rtt: RttSpec,
    /// Constant added to every RTT (s; `"350ms"` as the flag takes it).
    #[serde(with = "text::seconds")]
    pub extra_delay: f64,
    /// How each RTT is split between the directions: `uplink`, `downlink`, `fraction:F`.
    #[serde(with = "text")]
    pub split: SplitPolicy,
    /// Most datagrams waiting for release.
    pub queue: usize,
    /// Impairments of plant -> controller datagrams.
    pub up: DirImpairments,
    /// Impairments of controller -> plant datagrams.
    pub down: DirImpairments,
}

impl Default for NetworkSettings {
    fn default() -> Self {
        Self {
            rtt: RttSpec::BuiltinIspace,
            extra_delay: 0.0,
            split: SplitPolicy::Uplink,
            queue: 4096,
            up: DirImpairments::default(),
            down: DirImpairments::default(),
        }
    }
}

impl NetworkSettings {
    /// True when datagrams need a network between plant and controller (a delay or an
    /// impairment); otherwise they may go straight.
    pub fn is_impaired(&self) -> bool {
        self.rtt != RttSpec::None
            || self.extra_delay != 0.0
            || !self.up.is_none()
            || !self.down.is_none()
    }

    /// The RTT law's label: `builtin:ispace`, or `builtin:ispace+0.35s` with an extra delay.
    pub fn rtt_label(&self) -> String {
        if self.extra_delay != 0.0 {
            format!("{}+{}s", self.rtt, self.extra_delay)
        } else {
            self.rtt.to_string()
        }
    }
}

fn positive(key: &'static str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(setting(key, format!("{v} must be a positive number")))
    }
}

impl Scenario {
    /// Parse a scenario file's text; missing settings take their defaults, unknown ones
    /// are errors. The result is validated.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let s = Self::parse_toml(text)?;
        s.validate()?;
        Ok(s)
    }

    /// [`Scenario::from_toml`] without the validation (for a file that flags amend before
    /// it is validated).
    pub fn parse_toml(text: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Text(crate::ugv::params_line(text, &e)))
    }

    /// The scenario as a TOML file (every setting written, defaults included).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot write the scenario: {e}\n"))
    }

    /// Every file this scenario names (a path file, a robot file, the key file, a `hist:` or
    /// `trace:` file), as `f(name)`: the names a scenario file gives are relative to its
    /// folder, so its reader rebases them with `f = |n| dir.join(n)` (absolute names and
    /// builtin paths and robots are left alone by the caller's `f` and by this).
    pub fn map_files(&mut self, mut f: impl FnMut(&str) -> String) {
        let builtin =
            |p: &str| crate::path::Path::builtin(p.strip_prefix("builtin:").unwrap_or(p)).is_ok();
        if !builtin(&self.path) {
            let name = self
                .path
                .strip_prefix("file:")
                .unwrap_or(&self.path)
                .to_string();
            self.path = f(&name);
        }
        if let Some(r) = self.robot.file().map(str::to_string) {
            self.robot = RobotSource::Named(f(&r));
        }
        if let Some(k) = self.key_file.take() {
            self.key_file = Some(f(&k));
        }
        self.network.rtt = match &self.network.rtt {
            RttSpec::Hist(p) => RttSpec::Hist(f(p)),
            RttSpec::Trace(p) => RttSpec::Trace(f(p)),
            RttSpec::Ping(p) => RttSpec::Ping(f(p)),
            other => other.clone(),
        };
    }

    /// A short label: `<rtt label> <middleware> on <path>`.
    pub fn label(&self) -> String {
        format!(
            "{} {} on {}",
            self.network.rtt_label(),
            self.controller.middleware,
            self.path
        )
    }

    /// Check every value (the files it names are read by [`Resolved::new`]'s caller), in
    /// the order of the sections: the first invalid one is the error.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_plant()?;
        if self.path.trim().is_empty() {
            return Err(setting("path", "empty"));
        }
        if let RobotSource::Params(r) = &self.robot {
            r.validate().map_err(|e| setting("robot", e))?;
        }
        self.validate_controller()?;
        self.validate_tracker()?;
        self.gsm_config_for(&UgvParams::ana2())?;
        self.validate_network()
    }

    /// The plant's settings (and the goal radius, which the plant applies).
    fn validate_plant(&self) -> Result<(), ScenarioError> {
        let p = &self.plant;
        if !(p.period.is_finite() && p.period > 0.0 && p.period <= 1.0) {
            return Err(setting(
                "plant.period",
                format!("{} must be in (0, 1] s", p.period),
            ));
        }
        positive("plant.watchdog", p.watchdog)?;
        positive("plant.resend_initial", p.resend_initial)?;
        positive("plant.max_time", p.max_time)?;
        positive("goal_radius", self.goal_radius)?;
        if let Some(w) = p.weights {
            if !(w.w1.is_finite() && w.w2.is_finite() && w.w1 >= 0.0 && w.w2 >= 0.0) {
                return Err(setting(
                    "plant.weights",
                    "expected two non-negative numbers w1,w2",
                ));
            }
        }
        Ok(())
    }

    /// The controller's settings but its tracker's.
    fn validate_controller(&self) -> Result<(), ScenarioError> {
        let p = &self.plant;
        let c = &self.controller;
        positive("controller.epsilon", c.epsilon)?;
        positive("controller.k_max", c.k_max)?;
        if let Some(n) = c.nte_window {
            if n == 0 || n > 100_000 {
                return Err(setting(
                    "controller.nte_window",
                    format!("{n} must be in 1..=100000"),
                ));
            }
        }
        if c.max_sessions == 0 {
            return Err(setting("controller.max_sessions", "must be at least 1"));
        }
        positive("controller.session_idle", c.session_idle)?;
        positive("controller.cpu_budget", c.cpu_budget)?;
        if c.max_sessions_per_source == 0 {
            return Err(setting(
                "controller.max_sessions_per_source",
                "must be at least 1",
            ));
        }
        if c.source_rate.is_nan() || c.source_rate < 1.0 {
            return Err(setting(
                "controller.source_rate",
                format!("{} must be at least 1 datagram a second", c.source_rate),
            ));
        }
        if !(c.playout_delay.is_finite() && (0.0..=MAX_RTT_S).contains(&c.playout_delay)) {
            return Err(setting(
                "controller.playout_delay",
                format!("{} must be in [0, {MAX_RTT_S}] s", c.playout_delay),
            ));
        }
        positive("controller.speed_tolerance", c.speed_tolerance)?;
        // The buffer (and `hold`) keeps the robot on one command for the playout delay:
        // a watchdog as short would stop the robot between every two commands.
        let holds = c.middleware.descriptor().holds;
        if holds && c.playout_delay >= p.watchdog {
            return Err(setting(
                "controller.playout_delay",
                format!(
                    "{} s must be shorter than the plant's watchdog ({} s, {}) with the {} middleware",
                    c.playout_delay,
                    p.watchdog,
                    flag_of("plant.watchdog").unwrap_or("--?"),
                    c.middleware
                ),
            ));
        }
        Ok(())
    }

    /// The parameters of the tracker the controller runs.
    fn validate_tracker(&self) -> Result<(), ScenarioError> {
        let t = &self.controller.tracker;
        match t.kind {
            TrackerName::Qc => {
                positive("controller.tracker.qc.alpha", t.qc.alpha)?;
                positive("controller.tracker.qc.d_max", t.qc.d_max)?;
                positive("controller.tracker.qc.d_min", t.qc.d_min)?;
                if !(t.qc.beta.is_finite() && t.qc.beta >= 0.0) {
                    return Err(setting(
                        "controller.tracker.qc.beta",
                        format!("{} must be >= 0", t.qc.beta),
                    ));
                }
            }
            TrackerName::Pp => {
                positive("controller.tracker.pp.d0", t.pp.d0)?;
                positive("controller.tracker.pp.speed", t.pp.speed)?;
            }
            TrackerName::Vp => {
                positive("controller.tracker.vp.d0", t.vp.d0)?;
                positive("controller.tracker.vp.speed", t.vp.speed)?;
                if t.vp.k.is_nan() || t.vp.k <= 1.0 {
                    return Err(setting(
                        "controller.tracker.vp.k",
                        format!("{} must be > 1 (inf gives Pure Pursuit)", t.vp.k),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The network's settings.
    fn validate_network(&self) -> Result<(), ScenarioError> {
        let n = &self.network;
        if !(n.extra_delay.is_finite() && (0.0..=MAX_RTT_S).contains(&n.extra_delay)) {
            return Err(setting(
                "network.extra_delay",
                format!("{} must be >= 0 s", n.extra_delay),
            ));
        }
        if n.queue == 0 {
            return Err(setting("network.queue", "must be at least 1"));
        }
        for (dir, d) in [(Dir::Up, &n.up), (Dir::Down, &n.down)] {
            d.validate_in(dir)?;
        }
        Ok(())
    }

    /// The GSM configuration for `robot` (the model-based FP runs the robot's model).
    fn gsm_config_for(&self, robot: &UgvParams) -> Result<crate::gsm::GsmConfig, ScenarioError> {
        let c = &self.controller;
        let mut gsm = crate::gsm::GsmConfig::preset(c.middleware.gsm_preset())
            .map_err(|e| setting("controller.middleware", e))?;
        gsm.gain_table = c.gain_table.clone();
        gsm.epsilon = c.epsilon;
        gsm.k_max = c.k_max;
        if gsm.fp_source != FpSource::Model {
            gsm.fp_source = c.fp_source;
        }
        if let Some(n) = c.nte_window {
            gsm.nte_window = n;
        }
        gsm.look_ahead = gsm.look_ahead || c.gs_look_ahead;
        gsm.robot = (gsm.fp_source == FpSource::Model).then(|| robot.clone());
        gsm.validate().map_err(|e| setting("controller", e))?;
        Ok(gsm)
    }
}

#[cfg(test)]
mod tests;
