//! `ispace.sim`: one run in virtual time, driven as `ispace sim` drives it (the same plant,
//! controller and network cores, `common::sim::run_loop_observed`), so J is the CLI's bit
//! for bit; the rows and the datagrams are collected as columns for numpy.

use crate::adapter::{self, Failure, Source};
use crate::json;
use crate::scenario::PyScenario;
use common::plant_core::{PlantCore, PlantSummary, TrajectoryRow};
use common::rtt::{Dir, ImpairCounts};
use common::scenario::{MiddlewareKind, Resolved, Scenario};
use proto::wire::{self, Packet};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use serde_json::json;
use std::collections::HashMap;

/// Trajectory columns, in this order (`Run.trajectory`).
pub const ROW_COLUMNS: [&str; 10] = [
    "t",
    "x",
    "y",
    "phi",
    "v",
    "omega",
    "distance",
    "v_ref",
    "omega_ref",
    "rtt",
];

/// Every row and datagram of a run, as columns.
#[derive(Default)]
pub struct Collected {
    pub rows: Vec<[f64; 10]>,
    /// Datagrams handed to the network: direction (0 up, 1 down), header seq, send and
    /// first arrival instants (NaN: never arrived).
    pub dir: Vec<u8>,
    pub seq: Vec<u64>,
    pub send_t: Vec<f64>,
    pub arrival_t: Vec<f64>,
    by_bytes: HashMap<Vec<u8>, usize>,
    /// Whether to keep the columns at all (the arena needs only the rows' distance).
    pub packets: bool,
    /// The last instant a command reached the plant, and the longest the robot moved
    /// since one (s; the arena's `unattended`, as `lab arena` watches it).
    last_command: f64,
    pub unattended: f64,
}

/// Speed above which the robot counts as moving (m/s; `lab arena`'s).
const MOVING_M_S: f64 = 0.005;

impl Collected {
    fn row(&mut self, r: &TrajectoryRow) {
        self.rows.push([
            r.t,
            r.pose.x,
            r.pose.y,
            r.pose.phi,
            r.vel.v,
            r.vel.omega,
            r.dist,
            r.cmd.v,
            r.cmd.omega,
            r.rtt,
        ]);
    }
}

impl common::sim::LoopObserver for Collected {
    fn row(&mut self, _plant: &PlantCore, row: &TrajectoryRow) {
        Collected::row(self, row);
        if row.vel.v.abs() > MOVING_M_S {
            self.unattended = self.unattended.max(row.t - self.last_command);
        }
    }
    fn applied(&mut self, now: f64, _plant: &PlantCore, _bytes: &[u8]) {
        self.last_command = now;
    }
    fn sent(&mut self, now: f64, dir: Dir, bytes: &[u8]) {
        if !self.packets {
            return;
        }
        self.by_bytes.insert(bytes.to_vec(), self.dir.len());
        self.dir.push(u8::from(dir == Dir::Down));
        self.seq.push(header_seq(bytes).unwrap_or(0));
        self.send_t.push(now);
        self.arrival_t.push(f64::NAN);
    }
    fn delivered(&mut self, now: f64, _dir: Dir, bytes: &[u8]) {
        if let Some(&i) = self.by_bytes.get(bytes) {
            if self.arrival_t[i].is_nan() {
                self.arrival_t[i] = now;
            }
        }
    }
}

/// The header's packet number of a datagram (sealed or not).
fn header_seq(bytes: &[u8]) -> Option<u64> {
    let p = wire::decode(bytes).ok().or_else(|| {
        let n = bytes.len().checked_sub(proto::auth::TAG_LEN)?;
        wire::decode(&bytes[..n]).ok()
    })?;
    Some(match p {
        Packet::Sensor(s) => s.header.seq,
        Packet::Control(c) => c.header.seq,
        Packet::Reference(r) => r.answer.header.seq,
    })
}

/// What a run gave, before Python's view of it.
pub struct Outcome {
    pub summary: PlantSummary,
    pub report: serde_json::Value,
    pub collected: Collected,
    pub prediction_p50: Option<f64>,
}

/// `scenario` resolved (its files read) as `ispace sim` resolves it; a bad file is a
/// `ValueError`.
pub fn resolve(s: Scenario) -> PyResult<Resolved> {
    shell::load::resolve(s).map_err(|e| PyValueError::new_err(format!("{e:#}")))
}

/// Run `r` in virtual time with `custom` in place of its middleware, as `ispace sim` runs
/// it (ispace/src/sim.rs).
pub fn simulate(
    r: &Resolved,
    custom: Option<common::middleware::CustomMiddleware>,
    mut collected: Collected,
) -> PyResult<Outcome> {
    let s = &r.scenario;
    let weights = common::baseline::weights(r);
    let mut plant_cfg = r.plant_config(&weights);
    if let Some(c) = &custom {
        plant_cfg.mode = c.plant_mode;
    }
    let mut cfg = r.controller_config();
    let name = custom
        .as_ref()
        .map_or_else(|| s.controller.middleware.to_string(), |c| c.name.clone());
    cfg.middleware.custom = custom;
    let common::sim::VirtualCores {
        mut plant,
        mut controller,
        mut net,
    } = common::sim::virtual_cores(r, plant_cfg, cfg)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let wall = std::time::Instant::now();
    let drops =
        common::sim::run_loop_observed(&mut plant, &mut controller, &mut net, &mut collected);
    let wall_s = wall.elapsed().as_secs_f64();
    let mut summary = plant.summary();
    summary.middleware = name;
    summary.rtt_model = s.network.rtt_label();
    let counts: [ImpairCounts; 2] = [net.impair_counts(Dir::Up), net.impair_counts(Dir::Down)];
    let pe = controller.prediction_errors().summary();
    // `summary.json` of `ispace sim` (ispace/src/report.rs), less the output folder and
    // the recording.
    let mut report = serde_json::to_value(&summary).map_err(val_err)?;
    let n = &s.network;
    let network = (!n.up.is_none() || !n.down.is_none()).then(|| {
        let dir = |i: usize| {
            json!({"dropped": drops[i], "duplicated": counts[i].duplicated,
                   "corrupted": counts[i].corrupted, "fifo_held": counts[i].fifo_held})
        };
        json!({"up": dir(0), "down": dir(1)})
    });
    if let serde_json::Value::Object(m) = &mut report {
        m.remove("scenario");
        let extra = json!({
            "mode": "sim",
            "scenario": s,
            "controller": controller.counters(),
            "network": network,
            "prediction_error": pe,
            "wall_s": wall_s,
            "speedup": summary.j2 / wall_s.max(1e-9),
            "extra_delay_s": s.network.extra_delay,
            "seed": s.seed,
            "gain_table": s.controller.gain_table.to_string(),
            "split": s.network.split.to_string(),
            "weights": weights.source.describe(),
        });
        if let serde_json::Value::Object(e) = extra {
            for (k, v) in e {
                if !(k == "network" && v.is_null()) {
                    m.insert(k, v);
                }
            }
        }
    }
    Ok(Outcome {
        prediction_p50: (pe.count > 0).then_some(pe.p50),
        summary,
        report,
        collected,
    })
}

/// `e` as a `ValueError`.
pub fn val_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The scenario and Python middleware of a `sim` call: `middleware` is a registry name
/// (it sets `controller.middleware`), a Python middleware instance or class, or `None`.
pub fn prepare(
    py: Python<'_>,
    scenario: Option<&PyScenario>,
    middleware: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
) -> PyResult<(Scenario, Option<(String, Source)>)> {
    let _ = py;
    let mut s = scenario.map_or_else(Scenario::default, |p| p.scenario.clone());
    if let Some(seed) = seed {
        s.seed = seed;
    }
    let mut python = None;
    if let Some(m) = middleware {
        if let Ok(name) = m.extract::<String>() {
            s.controller.middleware = name.parse().map_err(val_err)?;
        } else if m.hasattr("poll_command")? || m.is_callable() {
            // A Python middleware runs with the registry's `none` settings (its GSM
            // preset, a plant that applies every reply on arrival).
            s.controller.middleware = MiddlewareKind::NONE;
            python = Some((adapter::name_of(m), Source::of(m)));
        } else {
            return Err(PyTypeError::new_err(
                "middleware must be a compensator's name, a Middleware instance or a class",
            ));
        }
    }
    s.validate().map_err(val_err)?;
    Ok((s, python))
}

/// The raw result of `ispace.sim`; `ispace.Run` wraps it with numpy arrays.
#[pyclass(name = "RunData", module = "ispace._ispace", frozen)]
pub struct PyRunData {
    summary: PlantSummary,
    report: serde_json::Value,
    collected: Collected,
    prediction_p50: Option<f64>,
}

#[pymethods]
impl PyRunData {
    /// The median prediction error at each command's landing (m), if the middleware
    /// predicts.
    #[getter]
    fn prediction_error_p50(&self) -> Option<f64> {
        self.prediction_p50
    }
    #[getter]
    fn j(&self) -> f64 {
        self.summary.j
    }
    #[getter]
    fn j1(&self) -> f64 {
        self.summary.j1
    }
    #[getter]
    fn j2(&self) -> f64 {
        self.summary.j2
    }
    #[getter]
    fn reached_goal(&self) -> bool {
        self.summary.reached_goal
    }
    /// `summary.json`'s dict.
    fn summary(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json::to_py(py, &self.report)
    }
    /// The trajectory: column names and the rows as little-endian f64 bytes, row-major.
    fn trajectory<'py>(&self, py: Python<'py>) -> (Vec<&'static str>, Bound<'py, PyBytes>) {
        let flat: Vec<u8> = self
            .collected
            .rows
            .iter()
            .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()))
            .collect();
        (ROW_COLUMNS.to_vec(), PyBytes::new(py, &flat))
    }
    /// The datagrams: direction (u8), seq (u64), send_t and arrival_t (f64), as bytes.
    #[allow(clippy::type_complexity)]
    fn packets<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    ) {
        let c = &self.collected;
        let le64 = |v: &[u64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let lef = |v: &[f64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        (
            PyBytes::new(py, &c.dir),
            PyBytes::new(py, &le64(&c.seq)),
            PyBytes::new(py, &lef(&c.send_t)),
            PyBytes::new(py, &lef(&c.arrival_t)),
        )
    }
}

/// `ispace.sim`'s Rust half: one run, the interpreter released while only Rust runs.
#[pyfunction]
#[pyo3(signature = (scenario = None, *, middleware = None, seed = None))]
pub fn sim(
    py: Python<'_>,
    scenario: Option<PyRef<'_, PyScenario>>,
    middleware: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
) -> PyResult<PyRunData> {
    let (s, python) = prepare(py, scenario.as_deref(), middleware, seed)?;
    let r = resolve(s)?;
    let failure = Failure::default();
    let custom = python.map(|(name, src)| adapter::custom(name, src, failure.clone()));
    let collected = Collected {
        packets: true,
        ..Collected::default()
    };
    let o = py.detach(|| simulate(&r, custom, collected))?;
    if let Some(e) = failure.take() {
        return Err(e);
    }
    Ok(PyRunData {
        summary: o.summary,
        report: o.report,
        collected: o.collected,
        prediction_p50: o.prediction_p50,
    })
}
