//! Test support for this crate's own tests (compiled only under `cfg(test)`): the
//! controller of the dissertation's chapter 5 on a path. The cross-process tests' and the
//! controller crate's fixtures are in the workspace's test library (`tests/support`).

use crate::controller_core::{ControllerConfig, ControllerCore, TrackerKind};
use crate::gsm::GsmConfig;
use crate::middleware::MiddlewareSpec;
use crate::path::Path;
use crate::tracker::QcParams;
use crate::ugv::UgvParams;
use std::sync::Arc;

/// The controller of chapter 5 (QC tracker, the ANA2 robot's wheels) with the middleware
/// preset `middleware` on `path`, serving up to 16 plants.
pub(crate) fn controller(path: &Path, middleware: &str) -> ControllerCore<u32> {
    let p = UgvParams::ana2();
    let kind: crate::scenario::MiddlewareKind = middleware.parse().unwrap();
    ControllerCore::new(ControllerConfig {
        path: Arc::new(path.clone()),
        tracker: TrackerKind::Qc(QcParams::chapter5()),
        gsm: GsmConfig::preset(kind.gsm_preset()).unwrap(),
        middleware: MiddlewareSpec::new(kind),
        wheel_radius: p.r,
        half_track: p.b1,
        goal_radius: 0.05,
        max_sessions: 16,
        session_idle: 30.0,
        limits: Default::default(),
    })
}
