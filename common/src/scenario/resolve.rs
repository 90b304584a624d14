//! [`Resolved`]: a validated [`Scenario`] with the files it names already read, and the
//! configuration of each role derived from it. The caller (the I/O edge) reads the files;
//! nothing here touches the file system.

use super::{RobotSource, Scenario, ScenarioError, TrackerName};
use crate::controller_core::{ControllerConfig, TrackerKind};
use crate::path::Path;
use crate::plant_core::PlantConfig;
use crate::rtt::{DirImpairments, Impairments, RttModel, RttSpec, SplitPolicy};
use crate::ugv::{DiffDrive, UgvParams};
use proto::auth::Key;
use std::sync::Arc;

/// What a reader of files returns: the file's bytes, or why it could not be read.
pub type ReadFile<'a> = dyn FnMut(&str) -> Result<Vec<u8>, String> + 'a;

/// A scenario with its path, robot, key and RTT law loaded.
#[derive(Debug, Clone)]
pub struct Resolved {
    pub scenario: Scenario,
    pub path: Arc<Path>,
    pub robot: UgvParams,
    pub key: Option<Arc<Key>>,
    rtt_text: Option<String>,
}

/// The network's part of a scenario, as the delay proxy and the simulator take it.
#[derive(Debug, Clone)]
pub struct NetworkConfig {
    pub rtt: RttSpec,
    /// The text of the `hist:`/`trace:` file, if the law has one.
    pub rtt_text: Option<String>,
    pub extra_delay: f64,
    pub split: SplitPolicy,
    pub seed: u64,
    pub queue: usize,
    pub up: DirImpairments,
    pub down: DirImpairments,
}

impl Default for NetworkConfig {
    /// The default scenario's network.
    fn default() -> Self {
        let s = Scenario::default();
        let n = s.network;
        Self {
            rtt: n.rtt,
            rtt_text: None,
            extra_delay: n.extra_delay,
            split: n.split,
            seed: s.seed,
            queue: n.queue,
            up: n.up,
            down: n.down,
        }
    }
}

impl NetworkConfig {
    /// The seeded RTT law.
    pub fn rtt_model(&self) -> Result<RttModel, ScenarioError> {
        RttModel::new(
            &self.rtt,
            self.rtt_text.as_deref(),
            self.seed,
            self.extra_delay,
        )
        .map_err(|e| super::error::setting("network.rtt", format!("{}: {e}", self.rtt)))
    }

    /// The impairments of both directions, seeded.
    pub fn impairments(&self) -> Impairments {
        Impairments::new(self.up, self.down, self.seed)
    }
}

fn text(key: &'static str, name: &str, bytes: Vec<u8>) -> Result<String, ScenarioError> {
    String::from_utf8(bytes).map_err(|_| ScenarioError::file(key, name, "not UTF-8 text"))
}

impl Resolved {
    /// Validate `scenario` and read every file it names through `read`.
    pub fn new(scenario: Scenario, read: &mut ReadFile<'_>) -> Result<Self, ScenarioError> {
        scenario.validate()?;
        let rtt_text = read_rtt_text(&scenario, read)?;
        let r = Self::endpoint(scenario, read)?;
        let r = Self { rtt_text, ..r };
        r.network_config().rtt_model()?;
        Ok(r)
    }

    /// [`Resolved::new`] for the plant or the controller: every file but the RTT law's,
    /// which only the network needs (and which their hosts may not have). The network
    /// settings are still validated; [`Resolved::network_config`] then has no file text.
    pub fn endpoint(scenario: Scenario, read: &mut ReadFile<'_>) -> Result<Self, ScenarioError> {
        scenario.validate()?;
        let path = Arc::new(load_path(&scenario.path, read)?);
        let robot = match &scenario.robot {
            RobotSource::Params(p) => p.clone(),
            RobotSource::Named(_) => match scenario.robot.file() {
                None => UgvParams::ana2(),
                Some(f) => {
                    let bad = |e| ScenarioError::file("robot", f, e);
                    let t = text("robot", f, read(f).map_err(|e| bad(e.to_string()))?)?;
                    UgvParams::from_toml_str(&t).map_err(|e| bad(e.to_string()))?
                }
            },
        };
        let key = match &scenario.key_file {
            None => None,
            Some(f) => {
                let bytes = read(f).map_err(|e| ScenarioError::file("key_file", f, e))?;
                let key = Key::from_file_bytes(&bytes)
                    .map_err(|e| ScenarioError::file("key_file", f, e))?;
                Some(Arc::new(key))
            }
        };
        Ok(Self {
            scenario,
            path,
            robot,
            key,
            rtt_text: None,
        })
    }

    /// A scenario whose path and robot are already loaded (no key, no RTT law's file).
    pub(super) fn with_files(scenario: Scenario, path: Arc<Path>, robot: UgvParams) -> Self {
        Self {
            scenario,
            path,
            robot,
            key: None,
            rtt_text: None,
        }
    }

    /// The plant's configuration, with J's `weights` (the scenario's own or the builtin
    /// path's, [`Resolved::known_weights`], or normalised on this path's baseline run,
    /// `crate::baseline::weights`). Its id and epoch are the process's: set them after.
    pub fn plant_config(&self, weights: &super::Weights) -> PlantConfig {
        let s = &self.scenario;
        let p = &s.plant;
        PlantConfig {
            period: p.period,
            watchdog: p.watchdog,
            rto_initial: p.resend_initial,
            max_time: p.max_time,
            goal_radius: s.goal_radius,
            noise_seed: self.noise_seed(),
            weights: weights.cost,
            mode: self.middleware_spec().plant_mode(),
            loop_mode: p.loop_mode,
            key: self.key.clone(),
            ..PlantConfig::default()
        }
    }

    /// The camera noise's seed, if the plant adds camera noise.
    pub fn noise_seed(&self) -> Option<u64> {
        self.scenario.plant.noise.then_some(self.scenario.seed)
    }

    /// The middleware the controller runs, and what the plant must do for it.
    pub fn middleware_spec(&self) -> crate::middleware::MiddlewareSpec {
        let s = &self.scenario;
        crate::middleware::MiddlewareSpec {
            kind: s.controller.middleware,
            robot: self.robot.clone(),
            playout_delay: s.controller.playout_delay,
            period: s.plant.period,
            goal_radius: s.goal_radius,
            loop_mode: s.plant.loop_mode,
            speed_tolerance: s.controller.speed_tolerance,
            custom: None,
        }
    }

    /// The controller's configuration.
    pub fn controller_config(&self) -> ControllerConfig {
        let s = &self.scenario;
        let c = &s.controller;
        let t = &c.tracker;
        let tracker = match t.kind {
            TrackerName::Qc => TrackerKind::Qc(t.qc),
            TrackerName::Pp => TrackerKind::Pp(t.pp),
            TrackerName::Vp => TrackerKind::Vp(t.vp),
        };
        let gsm = s
            .gsm_config_for(&self.robot)
            .expect("validated in Resolved::new");
        ControllerConfig {
            path: self.path.clone(),
            tracker,
            gsm,
            middleware: self.middleware_spec(),
            drive: DiffDrive::of(&self.robot),
            goal_radius: s.goal_radius,
            max_sessions: c.max_sessions,
            session_idle: c.session_idle,
            limits: crate::controller_core::Limits {
                cpu_budget: c.cpu_budget,
                max_sessions_per_source: c.max_sessions_per_source,
                source_rate: c.source_rate,
            },
        }
    }

    /// The network's configuration (for the delay proxy and the simulator).
    pub fn network_config(&self) -> NetworkConfig {
        NetworkConfig::of(&self.scenario, self.rtt_text.clone())
    }
}

/// The text of the RTT law's `hist:`/`trace:` file, if it has one.
fn read_rtt_text(
    scenario: &Scenario,
    read: &mut ReadFile<'_>,
) -> Result<Option<String>, ScenarioError> {
    let spec = &scenario.network.rtt;
    match spec.file() {
        None => Ok(None),
        Some(f) => {
            let bytes = read(f).map_err(|e| {
                ScenarioError::file("network.rtt", spec, format!("cannot read {f}: {e}"))
            })?;
            Ok(Some(text("network.rtt", f, bytes)?))
        }
    }
}

impl NetworkConfig {
    fn of(scenario: &Scenario, rtt_text: Option<String>) -> Self {
        let n = &scenario.network;
        Self {
            rtt: n.rtt.clone(),
            rtt_text,
            extra_delay: n.extra_delay,
            split: n.split,
            seed: scenario.seed,
            queue: n.queue,
            up: n.up,
            down: n.down,
        }
    }

    /// The network of `scenario` alone, validated, reading only the RTT law's file: what
    /// a proxy needs, on a host that may not have the scenario's path, robot or key files.
    pub fn from_scenario(
        scenario: &Scenario,
        read: &mut ReadFile<'_>,
    ) -> Result<Self, ScenarioError> {
        scenario.validate()?;
        let net = Self::of(scenario, read_rtt_text(scenario, read)?);
        net.rtt_model()?;
        Ok(net)
    }
}

/// A builtin path (`ispace`, `turn90`, `halfcircle`, optionally `builtin:NAME`) or a path
/// file (`.toml` segments or `.csv` polyline, optionally `file:NAME`; docs/PATHS.md).
pub fn load_path(spec: &str, read: &mut ReadFile<'_>) -> Result<Path, ScenarioError> {
    let name = spec.strip_prefix("builtin:").unwrap_or(spec);
    if let Ok(p) = Path::builtin(name) {
        return Ok(p);
    }
    if spec.starts_with("builtin:") {
        return Path::builtin(name).map_err(|e| ScenarioError::unnamed_file("path", e));
    }
    let file = spec.strip_prefix("file:").unwrap_or(spec);
    let bytes = read(file).map_err(|e| {
        ScenarioError::file(
            "path",
            file,
            format!(
                "not a builtin path ({}) and unreadable: {e}",
                crate::path::builtin_names().join(", ")
            ),
        )
    })?;
    let t = text("path", file, bytes)?;
    let stem = std::path::Path::new(file)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(file);
    Path::parse(stem, &t).map_err(|e| ScenarioError::file("path", file, e))
}
