//! The values a middleware sees and gives, as Python classes: [`PyPose`], [`PyCommand`],
//! [`PySample`] and [`PyTrackerOutput`] (`proto::geom`, `common::middleware::Sample`,
//! `common::tracker::TrackerOutput`).

use common::middleware::Sample;
use common::tracker::TrackerOutput;
use proto::geom::{Command, Pose};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

/// A pose on the plane: position (m) and heading (rad).
#[pyclass(name = "Pose", module = "ispace", frozen, get_all, eq, from_py_object)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyPose {
    pub x: f64,
    pub y: f64,
    pub phi: f64,
}

#[pymethods]
impl PyPose {
    #[new]
    #[pyo3(signature = (x = 0.0, y = 0.0, phi = 0.0))]
    fn new(x: f64, y: f64, phi: f64) -> Self {
        Self { x, y, phi }
    }
    fn __repr__(&self) -> String {
        format!("Pose(x={}, y={}, phi={})", self.x, self.y, self.phi)
    }
    fn __iter__(slf: PyRef<'_, Self>) -> PyResult<Py<PyAny>> {
        let py = slf.py();
        let t = (slf.x, slf.y, slf.phi).into_pyobject(py)?;
        Ok(t.try_iter()?.into_any().unbind())
    }
}

impl From<Pose> for PyPose {
    fn from(p: Pose) -> Self {
        Self {
            x: p.x,
            y: p.y,
            phi: p.phi,
        }
    }
}

impl From<PyPose> for Pose {
    fn from(p: PyPose) -> Self {
        Pose::new(p.x, p.y, p.phi)
    }
}

/// A velocity command: linear (m/s) and angular (rad/s) speed.
#[pyclass(
    name = "Command",
    module = "ispace",
    frozen,
    get_all,
    eq,
    from_py_object
)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyCommand {
    pub v: f64,
    pub omega: f64,
}

#[pymethods]
impl PyCommand {
    #[new]
    #[pyo3(signature = (v = 0.0, omega = 0.0))]
    fn new(v: f64, omega: f64) -> Self {
        Self { v, omega }
    }
    fn __repr__(&self) -> String {
        format!("Command(v={}, omega={})", self.v, self.omega)
    }
    fn __iter__(slf: PyRef<'_, Self>) -> PyResult<Py<PyAny>> {
        let py = slf.py();
        let t = (slf.v, slf.omega).into_pyobject(py)?;
        Ok(t.try_iter()?.into_any().unbind())
    }
}

impl From<Command> for PyCommand {
    fn from(c: Command) -> Self {
        Self {
            v: c.v,
            omega: c.omega,
        }
    }
}

impl From<PyCommand> for Command {
    fn from(c: PyCommand) -> Self {
        Command::new(c.v, c.omega)
    }
}

/// What a middleware sees of one sensor sample.
///
/// `seq` and `t`: the sample's number and instant (plant clock, s); `applied_seq`: the
/// sample the command the robot applies answered (0: none yet); `pose`: the pose the
/// plant measured; `applied`: the command the robot reports holding; `measured`: the body
/// velocity from the reported wheel speeds.
#[pyclass(name = "Sample", module = "ispace", frozen, get_all)]
#[derive(Clone, Copy)]
pub struct PySample {
    pub seq: u64,
    pub t: f64,
    pub applied_seq: u64,
    pub pose: PyPose,
    pub applied: PyCommand,
    pub measured: PyCommand,
}

#[pymethods]
impl PySample {
    #[new]
    #[pyo3(signature = (seq, t, applied_seq, pose, applied, measured))]
    fn new(
        seq: u64,
        t: f64,
        applied_seq: u64,
        pose: PyPose,
        applied: PyCommand,
        measured: PyCommand,
    ) -> Self {
        Self {
            seq,
            t,
            applied_seq,
            pose,
            applied,
            measured,
        }
    }
    fn __repr__(&self) -> String {
        format!(
            "Sample(seq={}, t={}, applied_seq={}, pose={}, applied={}, measured={})",
            self.seq,
            self.t,
            self.applied_seq,
            self.pose.__repr__(),
            self.applied.__repr__(),
            self.measured.__repr__()
        )
    }
}

impl From<&Sample> for PySample {
    fn from(s: &Sample) -> Self {
        Self {
            seq: s.seq,
            t: s.t,
            applied_seq: s.applied_seq,
            pose: s.pose.into(),
            applied: s.applied.into(),
            measured: s.measured.into(),
        }
    }
}

/// The tracker's output on the pose the middleware gave: its command `cmd`, the
/// commanded curvature (1/m, signed), the reference point chosen on the path `(x, y)`
/// and its arc length `reference_d` (m).
#[pyclass(name = "TrackerOutput", module = "ispace", frozen, get_all)]
#[derive(Clone, Copy)]
pub struct PyTrackerOutput {
    pub cmd: PyCommand,
    pub curvature: f64,
    pub reference: (f64, f64),
    pub reference_d: f64,
}

#[pymethods]
impl PyTrackerOutput {
    fn __repr__(&self) -> String {
        format!(
            "TrackerOutput(cmd={}, curvature={}, reference={:?}, reference_d={})",
            self.cmd.__repr__(),
            self.curvature,
            self.reference,
            self.reference_d
        )
    }
}

impl From<&TrackerOutput> for PyTrackerOutput {
    fn from(o: &TrackerOutput) -> Self {
        Self {
            cmd: o.cmd.into(),
            curvature: o.curvature,
            reference: (o.reference[0], o.reference[1]),
            reference_d: o.reference_d,
        }
    }
}

/// A `Pose`, or any sequence of three numbers `(x, y, phi)`.
pub fn pose_of(ob: &Bound<'_, PyAny>) -> PyResult<Pose> {
    if let Ok(p) = ob.extract::<PyPose>() {
        return Ok(p.into());
    }
    match ob.extract::<(f64, f64, f64)>() {
        Ok((x, y, phi)) => Ok(Pose::new(x, y, phi)),
        Err(_) => Err(PyTypeError::new_err(format!(
            "expected a Pose or (x, y, phi), got {}",
            type_name(ob)
        ))),
    }
}

/// A `Command`, or any sequence of two numbers `(v, omega)`.
pub fn command_of(ob: &Bound<'_, PyAny>) -> PyResult<Command> {
    if let Ok(c) = ob.extract::<PyCommand>() {
        return Ok(c.into());
    }
    match ob.extract::<(f64, f64)>() {
        Ok((v, omega)) => Ok(Command::new(v, omega)),
        Err(_) => Err(PyTypeError::new_err(format!(
            "expected a Command or (v, omega), got {}",
            type_name(ob)
        ))),
    }
}

fn type_name(ob: &Bound<'_, PyAny>) -> String {
    ob.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}
