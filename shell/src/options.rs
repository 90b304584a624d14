//! Controller options shared by the `controller` binary and `ispace run`/`ispace sim`, so
//! both parse, validate and build the controller exactly the same way.

use crate::exit::config_err;
use clap::{Args, ValueEnum};
use common::controller_core::{ControllerConfig, TrackerKind};
use common::gsm::{GainTable, GsmConfig};
use common::tracker::{PpParams, QcParams, VpParams};
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TrackerArg {
    /// Quadratic Curve (Chapter V parameters).
    Qc,
    /// Pure Pursuit with --pp-d0 and --pp-speed.
    Pp,
    /// Vector Pursuit with --vp-d0, --vp-speed and --vp-k (docs/TRACKERS.md).
    Vp,
}

/// How the controller tracks and compensates.
#[derive(Args, Debug, Clone)]
pub struct ControllerArgs {
    /// Path to track: builtin name (ispace, turn90, halfcircle) or a path file.
    #[arg(long, default_value = "ispace")]
    pub path: String,
    /// Middleware: gsm (FP + GS), gsm+ (model-based FP: the full robot model run forward
    /// over the delay, and the look-ahead GS), gs, fp or none.
    #[arg(long, default_value = "gsm")]
    pub middleware: String,
    /// Gain table of the GS: 2d, bisection, kappa=K or tau=T.
    #[arg(long, default_value = "2d")]
    pub gain_table: String,
    /// GS tolerance epsilon (m).
    #[arg(long, default_value_t = 0.12)]
    pub epsilon: f64,
    /// NTE window (number of RTTs).
    #[arg(long)]
    pub nte_window: Option<usize>,
    /// FP velocity source: measured (the wheel speeds the plant reports: the robot's actual
    /// speed and turn rate, which lag the references; docs/GSM.md), reference (the
    /// command being applied, the dissertation's literal FP) or model (the full robot
    /// model run forward; what `--middleware gsm+` always uses).
    #[arg(long, default_value = "measured")]
    pub fp_source: String,
    /// Look-ahead GS: also schedule on the tightest path curvature the robot can reach
    /// before its next command acts.
    #[arg(long)]
    pub gs_look_ahead: bool,
    /// Path tracker.
    #[arg(long, value_enum, default_value_t = TrackerArg::Qc)]
    pub tracker: TrackerArg,
    /// QC speed gain alpha (m/s).
    #[arg(long, default_value_t = 0.45)]
    pub alpha: f64,
    /// Pure Pursuit look-ahead (m).
    #[arg(long, default_value_t = 0.15)]
    pub pp_d0: f64,
    /// Pure Pursuit speed (m/s).
    #[arg(long, default_value_t = 0.2)]
    pub pp_speed: f64,
    /// Vector Pursuit look-ahead (m).
    #[arg(long, default_value_t = 0.15)]
    pub vp_d0: f64,
    /// Vector Pursuit speed (m/s).
    #[arg(long, default_value_t = 0.2)]
    pub vp_speed: f64,
    /// Vector Pursuit gain k: rotation-screw correction time over translation-screw
    /// correction time; > 1, `inf` gives Pure Pursuit.
    #[arg(long, default_value_t = VpParams::DEFAULT_K)]
    pub vp_k: f64,
    /// Robot parameters: `ana2` or a robot TOML file.
    #[arg(long)]
    pub robot: Option<String>,
    /// Arrival radius (m) at the end of the path.
    #[arg(long, default_value_t = 0.05)]
    pub goal_radius: f64,
}

fn positive(name: &str, v: f64) -> anyhow::Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(config_err(name, format!("{v} must be a positive number")))
    }
}

impl ControllerArgs {
    /// The GSM configuration these options select.
    pub fn gsm(&self) -> anyhow::Result<GsmConfig> {
        let mut gsm =
            GsmConfig::preset(&self.middleware).map_err(|e| config_err("--middleware", e))?;
        gsm.gain_table =
            GainTable::parse(&self.gain_table).map_err(|e| config_err("--gain-table", e))?;
        gsm.epsilon = positive("--epsilon", self.epsilon)?;
        let source = match self.fp_source.as_str() {
            "reference" => common::gsm::FpSource::Reference,
            "measured" => common::gsm::FpSource::Measured,
            "model" => common::gsm::FpSource::Model,
            other => {
                return Err(config_err(
                    "--fp-source",
                    format!("`{other}` (expected reference, measured or model)"),
                ))
            }
        };
        if gsm.fp_source != common::gsm::FpSource::Model {
            gsm.fp_source = source;
        }
        if let Some(n) = self.nte_window {
            if n == 0 || n > 100_000 {
                return Err(config_err(
                    "--nte-window",
                    format!("{n} must be in 1..=100000"),
                ));
            }
            gsm.nte_window = n;
        }
        gsm.look_ahead = gsm.look_ahead || self.gs_look_ahead;
        gsm.validate().map_err(|e| config_err("middleware", e))?;
        Ok(gsm)
    }

    /// The full controller configuration (loads the path and robot files).
    pub fn build(&self) -> anyhow::Result<ControllerConfig> {
        let path = crate::load::path(&self.path)?;
        let robot = crate::load::robot(self.robot.as_deref())?;
        let tracker = match self.tracker {
            TrackerArg::Qc => TrackerKind::Qc(QcParams {
                alpha: positive("--alpha", self.alpha)?,
                ..QcParams::chapter5()
            }),
            TrackerArg::Pp => TrackerKind::Pp(PpParams {
                d0: positive("--pp-d0", self.pp_d0)?,
                speed: positive("--pp-speed", self.pp_speed)?,
            }),
            TrackerArg::Vp => {
                if self.vp_k.is_nan() || self.vp_k <= 1.0 {
                    return Err(config_err(
                        "--vp-k",
                        format!("{} must be > 1 (inf gives Pure Pursuit)", self.vp_k),
                    ));
                }
                TrackerKind::Vp(VpParams {
                    d0: positive("--vp-d0", self.vp_d0)?,
                    speed: positive("--vp-speed", self.vp_speed)?,
                    k: self.vp_k,
                })
            }
        };
        let mut gsm = self.gsm()?;
        if gsm.fp_source == common::gsm::FpSource::Model {
            gsm.robot = Some(robot.clone());
        }
        Ok(ControllerConfig {
            path: Arc::new(path),
            tracker,
            gsm,
            wheel_radius: robot.r,
            half_track: robot.b1,
            goal_radius: positive("--goal-radius", self.goal_radius)?,
            max_sessions: 4096,
            session_idle: 30.0,
        })
    }

    /// The same options as command-line arguments (to start a `controller` process).
    pub fn to_args(&self) -> Vec<String> {
        let mut a: Vec<String> = vec![
            "--path".into(),
            self.path.clone(),
            "--middleware".into(),
            self.middleware.clone(),
            "--gain-table".into(),
            self.gain_table.clone(),
            "--epsilon".into(),
            self.epsilon.to_string(),
            "--fp-source".into(),
            self.fp_source.clone(),
            "--tracker".into(),
            match self.tracker {
                TrackerArg::Qc => "qc".into(),
                TrackerArg::Pp => "pp".into(),
                TrackerArg::Vp => "vp".into(),
            },
            "--alpha".into(),
            self.alpha.to_string(),
            "--pp-d0".into(),
            self.pp_d0.to_string(),
            "--pp-speed".into(),
            self.pp_speed.to_string(),
            "--vp-d0".into(),
            self.vp_d0.to_string(),
            "--vp-speed".into(),
            self.vp_speed.to_string(),
            "--vp-k".into(),
            self.vp_k.to_string(),
            "--goal-radius".into(),
            self.goal_radius.to_string(),
        ];
        if self.gs_look_ahead {
            a.push("--gs-look-ahead".into());
        }
        if let Some(n) = self.nte_window {
            a.extend(["--nte-window".into(), n.to_string()]);
        }
        if let Some(r) = &self.robot {
            a.extend(["--robot".into(), r.clone()]);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        c: ControllerArgs,
    }

    fn parse(extra: &[&str]) -> ControllerArgs {
        Cli::parse_from(std::iter::once("t").chain(extra.iter().copied())).c
    }

    #[test]
    fn vp_options_build_and_round_trip() {
        let a = parse(&["--tracker", "vp", "--vp-d0", "0.2", "--vp-k", "inf"]);
        let cfg = a.build().unwrap();
        assert_eq!(
            cfg.tracker,
            TrackerKind::Vp(VpParams {
                d0: 0.2,
                speed: 0.2,
                k: f64::INFINITY
            })
        );
        let args = a.to_args();
        let b = parse(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(b.build().unwrap().tracker, cfg.tracker);
        for bad in [["--vp-k", "1"], ["--vp-k", "NaN"], ["--vp-d0", "0"]] {
            let a = parse(&["--tracker", "vp", bad[0], bad[1]]);
            assert!(a.build().is_err(), "{bad:?}");
        }
    }
}
