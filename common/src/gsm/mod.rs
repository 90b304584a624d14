//! The Gain Scheduler Middleware (dissertation Chapters IV-V, Appendix C; `docs/GSM.md`):
//! Network Traffic Estimator (NTE), Feedback Preprocessor (FP) and Gain Scheduler (GS),
//! each switchable.
//!
//! * [`nte`]: FIFO of RTTs, `tau_hat = max(median, mean)`.
//! * [`fp`]: unicycle prediction of the pose when the command lands.
//! * [`gs`]: the `J_A_hat` law and `K_new` by bisection.
//! * [`table`]: precomputed 2-D / 1-D `K_new` tables ([`GainSchedule`]).
//!
//! This file holds the configuration ([`GainTable`], [`GsmConfig`]) and [`Gsm`], the
//! per-session middleware, which `controller_core` runs for every plant session. See
//! `docs/GSM.md` for the design choices.

pub mod ahead;
pub mod fp;
pub mod gs;
pub mod nte;
pub mod predict;
pub mod table;

#[cfg(test)]
mod tests;

use std::fmt;
use std::sync::Arc;

use crate::tracker::TrackerOutput;
use proto::geom::{Command, Pose};

pub use fp::fp_predict;
pub use gs::{j_a_hat, k_new_bisection};
pub use nte::{Nte, DEFAULT_NTE_WINDOW};
pub use table::GainSchedule;

/// Chapter V tolerance epsilon (m).
pub const DEFAULT_EPSILON: f64 = 0.12;
/// The robot's top speed K_max (m/s).
pub const DEFAULT_K_MAX: f64 = 1.0;
/// Names accepted by [`GsmConfig::preset`].
pub const PRESET_NAMES: [&str; 5] = ["gsm", "gsm+", "gs", "fp", "none"];

/// Errors in GSM configuration (bad table spec etc.).
#[derive(Debug, thiserror::Error)]
pub enum GsmError {
    #[error("gain table: {0}")]
    Table(String),
    #[error("middleware: {0}")]
    Middleware(String),
}

/// Which gain law the GS uses.
#[derive(Debug, Clone, PartialEq)]
pub enum GainTable {
    /// Exact bisection on `J_A_hat(K) <= epsilon` every call.
    Bisection,
    /// 2-D table `K_new(kappa, tau)`, bilinear interpolation.
    TwoD,
    /// 1-D table over tau with kappa fixed.
    KappaFixed(f64),
    /// 1-D table over kappa with tau fixed.
    TauFixed(f64),
}

impl GainTable {
    /// Parse the CLI form: `2d`, `bisection`, `kappa=K`, `tau=T` (seconds).
    ///
    /// Keywords are case-insensitive and surrounding blanks are ignored. `K` is a
    /// curvature in 1/m (its sign is dropped: only `|kappa|` matters). `T` is a delay in
    /// seconds, optionally suffixed `s`, or in milliseconds with the suffix `ms`
    /// (`tau=0.2369`, `tau=0.2369s` and `tau=236.9ms` are the same); it must be `>= 0`.
    pub fn parse(s: &str) -> Result<Self, GsmError> {
        let text = s.trim();
        let lower = text.to_ascii_lowercase();
        match lower.as_str() {
            "2d" => return Ok(GainTable::TwoD),
            "bisection" => return Ok(GainTable::Bisection),
            _ => {}
        }
        let bad = |what: &str| GsmError::Table(format!("{what} in `{text}`"));
        if let Some(v) = lower.strip_prefix("kappa=") {
            let v = v.trim();
            return match v.parse::<f64>() {
                Ok(k) if k.is_finite() => Ok(GainTable::KappaFixed(k.abs())),
                _ => Err(bad(&format!(
                    "bad curvature `{v}` (want a finite number, 1/m)"
                ))),
            };
        }
        if let Some(v) = lower.strip_prefix("tau=") {
            let v = v.trim();
            let (num, scale) = if let Some(n) = v.strip_suffix("ms") {
                (n, 1e-3)
            } else if let Some(n) = v.strip_suffix('s') {
                (n, 1.0)
            } else {
                (v, 1.0)
            };
            return match num.trim().parse::<f64>() {
                Ok(t) if t.is_finite() && t >= 0.0 => Ok(GainTable::TauFixed(t * scale)),
                _ => Err(bad(&format!(
                    "bad delay `{v}` (want seconds >= 0 like 0.2369, or 236.9ms)"
                ))),
            };
        }
        Err(GsmError::Table(format!(
            "unknown gain table `{text}` (known: 2d, bisection, kappa=K, tau=T)"
        )))
    }
}

impl fmt::Display for GainTable {
    /// The CLI form accepted by [`GainTable::parse`].
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GainTable::Bisection => write!(f, "bisection"),
            GainTable::TwoD => write!(f, "2d"),
            GainTable::KappaFixed(k) => write!(f, "kappa={k}"),
            GainTable::TauFixed(t) => write!(f, "tau={t}"),
        }
    }
}

/// Where the FP takes the robot's velocity from while predicting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FpSource {
    /// The command the robot is applying (the dissertation's FP).
    Reference,
    /// The measured wheel speeds (encoders).
    Measured,
    /// The full UGV model run forward from the reported state ([`predict`]); needs
    /// [`GsmConfig::robot`] (falls back to `Measured` without it).
    Model,
}

/// GSM configuration. [`GsmConfig::preset`] gives the four CLI presets.
#[derive(Debug, Clone, PartialEq)]
pub struct GsmConfig {
    pub nte_window: usize,
    pub use_fp: bool,
    pub use_gs: bool,
    pub fp_source: FpSource,
    pub gain_table: GainTable,
    /// GS tolerance epsilon (m); Chapter V uses 0.12.
    pub epsilon: f64,
    /// Top speed K_max (m/s).
    pub k_max: f64,
    /// The robot's parameters, for the model-based FP ([`FpSource::Model`]).
    pub robot: Option<crate::ugv::UgvParams>,
    /// Look-ahead GS ([`ahead`]): schedule on the tightest path curvature ahead too.
    pub look_ahead: bool,
    /// The gain table already built for these settings ([`GsmConfig::prepared`]), shared
    /// by every [`Gsm`] built from this configuration.
    pub schedule: Prebuilt,
}

/// A gain table built ahead ([`GsmConfig::prepared`]), or none. It is a cache of a pure
/// function of the settings beside it: it never makes two configurations differ.
#[derive(Clone, Default)]
pub struct Prebuilt(Option<Arc<GainSchedule>>);

impl PartialEq for Prebuilt {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl fmt::Debug for Prebuilt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.0.is_some() { "built" } else { "none" })
    }
}

impl GsmConfig {
    /// Preset by CLI name: `gsm` (NTE+FP+GS), `gs` (NTE+GS), `fp` (NTE+FP), `none`.
    ///
    /// All presets use epsilon 0.12 m, K_max 1 m/s, the reference-command FP, the 2-D
    /// table and [`DEFAULT_NTE_WINDOW`]; they differ only in `use_fp` / `use_gs`, except
    /// `gsm+` (NTE + model-based FP + look-ahead GS): the full GSM with
    /// [`FpSource::Model`], the Ana2 robot (replace `robot` for another robot) and
    /// `look_ahead` on ([`ahead`]).
    /// Names are case-insensitive.
    pub fn preset(name: &str) -> Result<Self, GsmError> {
        let lower = name.trim().to_ascii_lowercase();
        let (use_fp, use_gs) = match lower.as_str() {
            "gsm" | "gsm+" => (true, true),
            "gs" => (false, true),
            "fp" => (true, false),
            "none" => (false, false),
            _ => {
                return Err(GsmError::Middleware(format!(
                    "unknown preset `{}` (known: {})",
                    name.trim(),
                    PRESET_NAMES.join(", ")
                )))
            }
        };
        let plus = lower == "gsm+";
        Ok(Self {
            nte_window: DEFAULT_NTE_WINDOW,
            use_fp,
            use_gs,
            fp_source: if plus {
                FpSource::Model
            } else {
                FpSource::Reference
            },
            gain_table: GainTable::TwoD,
            epsilon: DEFAULT_EPSILON,
            k_max: DEFAULT_K_MAX,
            robot: plus.then(crate::ugv::UgvParams::ana2),
            look_ahead: plus,
            schedule: Prebuilt::default(),
        })
    }

    /// This configuration with its gain table built, once, for every [`Gsm`] built from it
    /// (one per session: the controller core prepares its configuration when it starts).
    pub fn prepared(self) -> Self {
        let schedule = Prebuilt(Some(self.schedule()));
        Self { schedule, ..self }
    }

    /// The gain table [`Gsm::new`] schedules with: the chosen one when GS is on, else
    /// exact bisection (which needs no table). The prebuilt one if it was built for these
    /// settings, else built now.
    fn schedule(&self) -> Arc<GainSchedule> {
        let law = if self.use_gs {
            &self.gain_table
        } else {
            &GainTable::Bisection
        };
        match &self.schedule.0 {
            Some(s) if s.is_for(law, self.epsilon, self.k_max) => s.clone(),
            _ => Arc::new(GainSchedule::new(law, self.epsilon, self.k_max)),
        }
    }

    /// Check the numeric fields (for configuration files / CLI overrides).
    pub fn validate(&self) -> Result<(), GsmError> {
        let bad = |m: String| Err(GsmError::Middleware(m));
        if self.nte_window == 0 {
            return bad("nte_window must be at least 1".into());
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad(format!(
                "epsilon {} must be finite and > 0 (m)",
                self.epsilon
            ));
        }
        if !(self.k_max.is_finite() && self.k_max > 0.0) {
            return bad(format!("k_max {} must be finite and > 0 (m/s)", self.k_max));
        }
        match self.gain_table {
            GainTable::KappaFixed(k) if !k.is_finite() => {
                Err(GsmError::Table(format!("bad curvature `{k}` in kappa=")))
            }
            GainTable::TauFixed(t) if !(t.is_finite() && t >= 0.0) => {
                Err(GsmError::Table(format!("bad delay `{t}` in tau=")))
            }
            _ => Ok(()),
        }
    }
}

impl Default for GsmConfig {
    /// The full middleware (`gsm` preset).
    fn default() -> Self {
        Self {
            nte_window: DEFAULT_NTE_WINDOW,
            use_fp: true,
            use_gs: true,
            fp_source: FpSource::Reference,
            gain_table: GainTable::TwoD,
            epsilon: DEFAULT_EPSILON,
            k_max: DEFAULT_K_MAX,
            robot: None,
            look_ahead: false,
            schedule: Prebuilt::default(),
        }
    }
}

/// The middleware for one plant session.
///
/// The gain table is built once in [`Gsm::new`] from `config` and shared behind an `Arc`,
/// so cloning a `Gsm` (one per session) is cheap. Changing `config.gain_table`,
/// `epsilon`, `k_max` or `nte_window` after construction has no effect on the table or
/// the FIFO; build a new `Gsm` instead. `use_fp`, `use_gs` and `fp_source` are read on
/// every call.
#[derive(Debug, Clone)]
pub struct Gsm {
    pub config: GsmConfig,
    pub nte: Nte,
    schedule: Arc<GainSchedule>,
}

impl Gsm {
    /// Build from a config: its prebuilt table ([`GsmConfig::prepared`]), or one built now.
    ///
    /// The chosen table is built only when GS is on; otherwise (and for `bisection`) the
    /// schedule answers by exact bisection, which needs no table.
    pub fn new(config: GsmConfig) -> Self {
        let nte = Nte::new(config.nte_window);
        let schedule = config.schedule();
        Self {
            config,
            nte,
            schedule,
        }
    }

    /// Feed one measured RTT (seconds).
    pub fn handle_rtt(&mut self, rtt: f64) {
        self.nte.handle_rtt(rtt)
    }

    /// Current delay estimate `tau_hat` (0 before any RTT).
    pub fn tau_hat(&self) -> f64 {
        self.nte.estimate().unwrap_or(0.0)
    }

    /// Forget the RTT history (new session); the table is kept.
    pub fn reset(&mut self) {
        self.nte.clear();
    }

    /// The precomputed GS law (shared between clones).
    pub fn gain_schedule(&self) -> &Arc<GainSchedule> {
        &self.schedule
    }

    /// `K_new(|kappa|, tau_hat)` (m/s) from the schedule, for logging.
    pub fn k_new(&self, kappa: f64) -> f64 {
        self.schedule.k_new(kappa, self.tau_hat())
    }

    /// FP stage: the pose to feed the tracker. `applied` is the command the robot reports
    /// applying, `measured` its measured body velocity. Identity when FP is off.
    ///
    /// Predicts `tau_hat` ahead with the velocity chosen by `config.fp_source`; identity
    /// when `tau_hat == 0` or that velocity is not finite.
    pub fn preprocess(&self, pose: Pose, applied: Command, measured: Command) -> Pose {
        if !self.config.use_fp {
            return pose;
        }
        let vel = match (self.config.fp_source, &self.config.robot) {
            (FpSource::Reference, _) => applied,
            (FpSource::Measured, _) | (FpSource::Model, None) => measured,
            (FpSource::Model, Some(robot)) => {
                return predict::model_predict(robot, pose, measured, applied, self.tau_hat())
            }
        };
        fp_predict(pose, vel, self.tau_hat())
    }

    /// GS stage: rescale the tracker's command for the current `tau_hat`. Identity when GS
    /// is off.
    ///
    /// `v = sign(K) min(|K|, K_new(|kappa|, tau_hat))`, `omega = v kappa` with the
    /// tracker's curvature `kappa`. If the curvature is not finite (a turn on the spot),
    /// `v = 0` and the turn rate is limited by the same law's limit, `|omega tau| <=
    /// epsilon`. A non-finite tracker command, or any non-finite result, gives STOP.
    pub fn schedule(&self, out: &TrackerOutput) -> Command {
        let cmd = out.cmd;
        if !cmd.is_finite() {
            return Command::STOP;
        }
        if !self.config.use_gs {
            return cmd;
        }
        let tau = self.tau_hat();
        let mut kappa = out.curvature;
        if !kappa.is_finite() && cmd.v != 0.0 {
            kappa = cmd.omega / cmd.v;
        }
        let result = if kappa.is_finite() {
            let k_new = self.schedule.k_new(kappa, tau);
            let speed = cmd.v.signum() * cmd.v.abs().min(k_new);
            Command::new(speed, speed * kappa)
        } else {
            let w_max = if tau > 0.0 {
                self.schedule.epsilon() / tau
            } else {
                f64::INFINITY
            };
            Command::new(0.0, cmd.omega.signum() * cmd.omega.abs().min(w_max))
        };
        if result.is_finite() {
            result
        } else {
            Command::STOP
        }
    }
}
