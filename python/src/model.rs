//! The model helpers a predictor in Python needs, on the Rust cores: the robot model run
//! over a horizon through a schedule of commands ([`PyRobot`], `common::gsm::predict`)
//! and the path's distance and nearest point ([`PyPath`], `common::path`).

use crate::types::{command_of, pose_of, PyPose};
use common::gsm::predict::predict_through;
use common::path::Path;
use common::ugv::UgvParams;
use proto::geom::Command;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Arc;

/// The robot's model (motor lag included): the one the plant simulates and the
/// predictors run.
#[pyclass(name = "Robot", module = "ispace", frozen)]
#[derive(Clone)]
pub struct PyRobot {
    pub params: UgvParams,
}

#[pymethods]
impl PyRobot {
    /// The builtin Ana2 (the default robot).
    #[new]
    fn new() -> Self {
        Self {
            params: UgvParams::ana2(),
        }
    }

    /// The pose `horizon` seconds after a sample of `pose` moving at `measured` while
    /// holding `applied`, each `(offset, command)` of `schedule` taking over at its offset
    /// (s after the sample, in order). Non-finite input gives `pose` back.
    #[pyo3(signature = (pose, measured, applied, horizon, schedule = None))]
    fn predict(
        &self,
        pose: &Bound<'_, PyAny>,
        measured: &Bound<'_, PyAny>,
        applied: &Bound<'_, PyAny>,
        horizon: f64,
        schedule: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyPose> {
        let sched = schedule_of(schedule)?;
        let p = predict_through(
            &self.params,
            pose_of(pose)?,
            command_of(measured)?,
            command_of(applied)?,
            sched,
            horizon,
        );
        Ok(p.into())
    }

    /// The robot's parameters (`b1`, `r`, ...) as a dict.
    fn params(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        crate::json::to_py(py, &self.params)
    }

    fn __repr__(&self) -> String {
        "Robot(...)".into()
    }
}

/// `(offset, command)` pairs from any iterable of them.
fn schedule_of(schedule: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<(f64, Command)>> {
    let Some(s) = schedule else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for item in s.try_iter()? {
        let item = item?;
        let (offset, cmd): (f64, Bound<'_, PyAny>) = item.extract()?;
        out.push((offset, command_of(&cmd)?));
    }
    Ok(out)
}

/// A path to track: its length, points, and the nearest point to a position.
#[pyclass(name = "Path", module = "ispace", frozen)]
#[derive(Clone)]
pub struct PyPath {
    pub path: Arc<Path>,
}

#[pymethods]
impl PyPath {
    /// A builtin path by name (`ispace`, `turn90`, `halfcircle`).
    #[new]
    fn new(name: &str) -> PyResult<Self> {
        let path = Path::builtin(name).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self {
            path: Arc::new(path),
        })
    }

    #[getter]
    fn name(&self) -> String {
        self.path.name().to_string()
    }

    /// Its length (m).
    #[getter]
    fn length(&self) -> f64 {
        self.path.length()
    }

    /// The distance (m) from `(x, y)` to the path.
    fn distance(&self, x: f64, y: f64) -> f64 {
        self.path.nearest(x, y).distance
    }

    /// The path's point nearest to `(x, y)`: `(d, px, py, distance)`, its arc length `d`
    /// (m), its position and its distance to `(x, y)` (m).
    fn nearest(&self, x: f64, y: f64) -> (f64, f64, f64, f64) {
        let n = self.path.nearest(x, y);
        let [px, py] = self.path.point(n.d);
        (n.d, px, py, n.distance)
    }

    /// The point at arc length `d` (m), clamped to the path.
    fn point(&self, d: f64) -> (f64, f64) {
        let [x, y] = self.path.point(d);
        (x, y)
    }

    /// The heading (rad) and curvature (1/m) at arc length `d`.
    fn heading(&self, d: f64) -> f64 {
        self.path.heading(d)
    }
    fn curvature(&self, d: f64) -> f64 {
        self.path.curvature(d)
    }

    /// The start pose (where the plant starts) and the end point.
    fn start_pose(&self) -> PyPose {
        self.path.start_pose().into()
    }
    fn end(&self) -> (f64, f64) {
        let [x, y] = self.path.end();
        (x, y)
    }

    /// Whether `(x, y)` is within `radius` of the end (the goal check).
    fn at_goal(&self, x: f64, y: f64, radius: f64) -> bool {
        self.path.at_goal(x, y, radius)
    }

    fn __repr__(&self) -> String {
        format!(
            "Path({:?}, length={:.3})",
            self.path.name(),
            self.path.length()
        )
    }
}
