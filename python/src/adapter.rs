//! A Python object as a `common::middleware::Middleware`: each hook of the trait calls
//! the method of the same name (`handle_rtt`, `handle_sample`, `poll_pose`,
//! `handle_tracker`, `poll_command`, `tau_hat`), in the trait's call order, attached to
//! the interpreter for the call only. The first exception a hook raises is kept
//! ([`Failure`]); from then on the middleware answers STOP without calling Python, and the
//! caller raises it when the run ends.

use crate::model::{PyPath, PyRobot};
use crate::types::{command_of, pose_of, PySample, PyTrackerOutput};
use common::gsm::GsmConfig;
use common::middleware::{CustomMiddleware, Middleware, MiddlewareSpec, Sample};
use common::path::Path;
use common::plant_core::PlantMode;
use common::tracker::{Tracker, TrackerOutput};
use proto::geom::{Command, Pose};
use proto::wire::{Plan, ReferencePoint};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyType;
use std::sync::{Arc, Mutex};

/// The first exception a Python middleware raised, shared by its sessions and the caller.
#[derive(Clone, Default)]
pub struct Failure(Arc<Mutex<Option<PyErr>>>);

impl Failure {
    fn set(&self, hook: &str, e: PyErr) {
        if let Ok(mut slot) = self.0.lock() {
            if slot.is_none() {
                // The hook, as a note on the exception (Python >= 3.11 shows notes).
                Python::attach(|py| {
                    let note = format!("raised in the middleware's {hook}()");
                    let _ = e.value(py).call_method1("add_note", (note,));
                });
                *slot = Some(e);
            }
        }
    }

    /// Whether a hook has raised.
    pub fn failed(&self) -> bool {
        self.0.lock().map(|s| s.is_some()).unwrap_or(true)
    }

    /// The exception, if one was raised (taken: the next call gives `None`).
    pub fn take(&self) -> Option<PyErr> {
        self.0.lock().ok().and_then(|mut s| s.take())
    }
}

/// What a middleware is told when its session starts (`Middleware.start(ctx)`).
#[pyclass(name = "Context", module = "ispace", frozen, get_all)]
pub struct PyContext {
    /// The robot's model and the path, for predictors.
    pub robot: Py<PyRobot>,
    pub path: Py<PyPath>,
    /// The plant's sampling period (s), its loop (`stop-and-wait` or `periodic`), the
    /// arrival radius (m), the playout delay (s) and the delay estimator's window (RTTs).
    pub period: f64,
    #[pyo3(name = "loop")]
    pub loop_mode: String,
    pub goal_radius: f64,
    pub playout_delay: f64,
    pub nte_window: usize,
}

/// How sessions get their Python middleware: one instance for the only session, or a
/// class (any callable) called per session.
pub enum Source {
    Instance(Py<PyAny>),
    Factory(Py<PyAny>),
}

impl Source {
    /// A class (or any callable that is not a middleware instance) is a factory.
    pub fn of(ob: &Bound<'_, PyAny>) -> Self {
        let is_class = ob.is_instance_of::<PyType>();
        let has_hooks = ob.hasattr("poll_command").unwrap_or(false);
        if is_class || (ob.is_callable() && !has_hooks) {
            Source::Factory(ob.clone().unbind())
        } else {
            Source::Instance(ob.clone().unbind())
        }
    }
}

/// The name a Python middleware goes by in summaries and the arena: its class's.
pub fn name_of(ob: &Bound<'_, PyAny>) -> String {
    let named = if ob.is_instance_of::<PyType>() {
        ob.getattr("__name__")
    } else {
        ob.getattr("name")
            .or_else(|_| ob.get_type().getattr("__name__"))
    };
    named
        .and_then(|n| n.extract::<String>())
        .unwrap_or_else(|_| "python".into())
}

/// The spec's middleware replaced by the Python one of `source`; its exceptions go to
/// `failure`.
pub fn custom(name: String, source: Source, failure: Failure) -> CustomMiddleware {
    // `plans = True`: its replies carry plans the plant tracks.
    let plans = Python::attach(|py| {
        let ob = match &source {
            Source::Instance(o) | Source::Factory(o) => o.bind(py),
        };
        ob.getattr("plans")
            .and_then(|p| p.is_truthy())
            .unwrap_or(false)
    });
    let source = Arc::new(source);
    CustomMiddleware {
        plant_mode: if plans {
            PlantMode::TrackPlans
        } else {
            PlantMode::Apply
        },
        name,
        build: Arc::new(
            move |spec: &MiddlewareSpec, gsm: &GsmConfig, path: &Arc<Path>| {
                Box::new(PyMiddleware::start(
                    &source,
                    spec,
                    gsm,
                    path,
                    failure.clone(),
                )) as Box<dyn Middleware>
            },
        ),
    }
}

/// One session's Python middleware.
pub struct PyMiddleware {
    obj: Option<Py<PyAny>>,
    predicts: bool,
    /// Whether it has `poll_reference` and says `plans = True`.
    plans: bool,
    failure: Failure,
}

impl PyMiddleware {
    fn start(
        source: &Source,
        spec: &MiddlewareSpec,
        gsm: &GsmConfig,
        path: &Arc<Path>,
        failure: Failure,
    ) -> Self {
        let made = Python::attach(|py| -> PyResult<(Py<PyAny>, bool, bool)> {
            let obj = match source {
                Source::Instance(o) => o.clone_ref(py),
                Source::Factory(f) => f.call0(py)?,
            };
            let ctx = PyContext {
                robot: Py::new(
                    py,
                    PyRobot {
                        params: spec.robot.clone(),
                    },
                )?,
                path: Py::new(py, PyPath { path: path.clone() })?,
                period: spec.period,
                loop_mode: spec.loop_mode.to_string(),
                goal_radius: spec.goal_radius,
                playout_delay: spec.playout_delay,
                nte_window: gsm.nte_window,
            };
            let b = obj.bind(py);
            if b.hasattr("start")? {
                b.call_method1("start", (ctx,))?;
            }
            let flag = |name: &str| -> PyResult<bool> {
                match b.getattr(name) {
                    Ok(p) => p.is_truthy(),
                    Err(_) => Ok(false),
                }
            };
            let plans = flag("plans")? && b.hasattr("poll_reference")?;
            let predicts = flag("predicts")?;
            Ok((obj, predicts, plans))
        });
        match made {
            Ok((obj, predicts, plans)) => Self {
                obj: Some(obj),
                predicts,
                plans,
                failure,
            },
            Err(e) => {
                failure.set("start", e);
                Self {
                    obj: None,
                    predicts: false,
                    plans: false,
                    failure,
                }
            }
        }
    }

    /// `f` on the object unless a hook has failed; its exception is kept, `None` then.
    fn call<T>(&self, hook: &str, f: impl FnOnce(&Bound<'_, PyAny>) -> PyResult<T>) -> Option<T> {
        let obj = self.obj.as_ref()?;
        if self.failure.failed() {
            return None;
        }
        Python::attach(|py| match f(obj.bind(py)) {
            Ok(v) => Some(v),
            Err(e) => {
                self.failure.set(hook, e);
                None
            }
        })
    }
}

impl Middleware for PyMiddleware {
    fn handle_rtt(&mut self, rtt: f64) {
        self.call("handle_rtt", |o| {
            o.call_method1("handle_rtt", (rtt,)).map(drop)
        });
    }
    fn handle_sample(&mut self, now: f64, sample: &Sample) {
        let s = PySample::from(sample);
        self.call("handle_sample", |o| {
            o.call_method1("handle_sample", (now, s)).map(drop)
        });
    }
    fn poll_pose(&self) -> Pose {
        self.call("poll_pose", |o| pose_of(&o.call_method0("poll_pose")?))
            .unwrap_or_default()
    }
    fn handle_tracker(&mut self, out: &TrackerOutput) {
        let t = PyTrackerOutput::from(out);
        self.call("handle_tracker", |o| {
            o.call_method1("handle_tracker", (t,)).map(drop)
        });
    }
    fn poll_command(&mut self) -> Command {
        let cmd = self
            .call("poll_command", |o| {
                command_of(&o.call_method0("poll_command")?)
            })
            .unwrap_or(Command::STOP);
        common::middleware::finite_or_stop(cmd)
    }
    fn tau_hat(&self) -> f64 {
        self.call("tau_hat", |o| {
            if o.hasattr("tau_hat")? {
                o.call_method0("tau_hat")?.extract::<f64>()
            } else {
                Ok(0.0)
            }
        })
        .unwrap_or(0.0)
    }
    fn predicts(&self) -> bool {
        self.predicts
    }
    fn poll_reference(&mut self, _tracker: &dyn Tracker, _path: &Path) -> Option<Plan> {
        if !self.plans {
            return None;
        }
        self.call("poll_reference", |o| {
            let r = o.call_method0("poll_reference")?;
            if r.is_none() {
                return Ok(None);
            }
            plan_of(&r).map(Some)
        })
        .flatten()
    }
}

/// A plan from `(start, spacing, [(pose, command), ...])`: its first point `start` s after
/// the sample, one every `spacing` s, at most `proto::wire::MAX_REFERENCE_POINTS`.
fn plan_of(ob: &Bound<'_, PyAny>) -> PyResult<Plan> {
    let (start, spacing, points): (f64, f64, Bound<'_, PyAny>) = ob.extract()?;
    let ns = |s: f64, what: &str| -> PyResult<u64> {
        if s.is_finite() && (0.0..=10.0).contains(&s) {
            Ok((s * 1e9).round() as u64)
        } else {
            Err(PyValueError::new_err(format!(
                "poll_reference: {what} {s} must be in [0, 10] s"
            )))
        }
    };
    let spacing_ns = u32::try_from(ns(spacing, "spacing")?)
        .map_err(|_| PyValueError::new_err("poll_reference: spacing too long"))?;
    if spacing_ns == 0 {
        return Err(PyValueError::new_err("poll_reference: spacing must be > 0"));
    }
    let mut plan = Plan::new(ns(start, "start")?, spacing_ns);
    for item in points.try_iter()? {
        let (pose, cmd): (Bound<'_, PyAny>, Bound<'_, PyAny>) = item?.extract()?;
        let p = ReferencePoint::new(pose_of(&pose)?, command_of(&cmd)?);
        if !plan.push(p) {
            return Err(PyValueError::new_err(format!(
                "poll_reference: more than {} points",
                proto::wire::MAX_REFERENCE_POINTS
            )));
        }
    }
    Ok(plan)
}
