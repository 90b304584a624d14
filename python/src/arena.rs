//! `ispace.arena`: compensators (the registry's by name, or Python classes) on scenarios
//! and loops, `runs` seeded virtual-time runs per cell, each cell's row as `ispace lab
//! arena --json` writes it (`common::analysis::arena`: the same statistics, the same
//! pairing by seed against the best of each scenario and loop).

use crate::adapter::{self, Failure, Source};
use crate::run::{resolve, simulate, Collected};
use crate::scenario::PyScenario;
use common::analysis::arena::{
    deviation, fixed as f, interval as ci, pair_with_best, verdict, versus_best, Cell, RunResult,
};
use common::middleware::CustomMiddleware;
use common::plant_core::LoopMode;
use common::scenario::{MiddlewareKind, Scenario};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use serde_json::{json, Value};
use std::fmt::Write as _;

/// One entrant: a registry compensator, or a Python class.
#[derive(Clone)]
struct Entrant {
    name: String,
    kind: MiddlewareKind,
    custom: Option<CustomMiddleware>,
}

fn val_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The scenario `base` in loop `lp` with `e`'s middleware, `seed`, as a run.
fn one(base: &Scenario, lp: LoopMode, e: &Entrant, seed: u64) -> PyResult<RunResult> {
    let mut s = base.clone();
    s.plant.loop_mode = lp;
    s.controller.middleware = e.kind;
    s.seed = seed;
    let r = resolve(s)?;
    let o = simulate(&r, e.custom.clone(), Collected::default())?;
    let rows: Vec<(f64, f64)> = o.collected.rows.iter().map(|r| (r[0], r[6])).collect();
    let (rms, worst) = deviation(&rows, o.summary.j2);
    Ok(RunResult {
        reached: o.summary.reached_goal,
        j: o.summary.j,
        j1: o.summary.j1,
        j2: o.summary.j2,
        rms,
        worst,
        pred: o.prediction_p50,
        unattended: o.collected.unattended,
        watchdog_stops: o.summary.watchdog_stops,
    })
}

/// `f` over `jobs` on every core, in order of `jobs`.
fn map<J: Sync, T: Send>(jobs: &[J], f: impl Fn(&J) -> PyResult<T> + Sync) -> PyResult<Vec<T>> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let chunk = jobs.len().div_ceil(threads.max(1)).max(1);
    let parts: Vec<PyResult<Vec<T>>> = std::thread::scope(|s| {
        let handles: Vec<_> = jobs
            .chunks(chunk)
            .map(|c| s.spawn(|| c.iter().map(&f).collect::<PyResult<Vec<T>>>()))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(val_err("an arena run panicked")))
            })
            .collect()
    });
    let mut out = Vec::with_capacity(jobs.len());
    for p in parts {
        out.extend(p?);
    }
    Ok(out)
}

/// The arena's result: its rows (`lab arena --json`'s cells) and its zero-delay run.
#[pyclass(name = "ArenaData", module = "ispace._ispace", frozen)]
pub struct PyArenaData {
    result: Value,
}

#[pymethods]
impl PyArenaData {
    /// `{"zero_delay": ..., "cells": [...]}`, as `lab arena --json` writes them.
    fn result(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        crate::json::to_py(py, &self.result)
    }
    /// The table as markdown.
    fn to_markdown(&self) -> String {
        markdown(&self.result)
    }
}

/// `ispace.arena`'s Rust half (the Python wrapper names the scenarios).
#[pyfunction]
#[pyo3(signature = (compensators, scenarios, runs, loops, seed))]
pub fn arena(
    py: Python<'_>,
    compensators: Vec<Bound<'_, PyAny>>,
    scenarios: Vec<(String, PyRef<'_, PyScenario>)>,
    runs: u64,
    loops: Vec<String>,
    seed: u64,
) -> PyResult<PyArenaData> {
    let failure = Failure::default();
    let entrants = entrants_of(&compensators, &failure)?;
    let loops: Vec<LoopMode> = loops
        .iter()
        .map(|l| l.parse::<LoopMode>().map_err(val_err))
        .collect::<PyResult<_>>()?;
    let scens: Vec<(String, Scenario)> = scenarios
        .iter()
        .map(|(n, s)| (n.clone(), s.scenario.clone()))
        .collect();
    if scens.is_empty() || loops.is_empty() {
        return Err(val_err("arena: no scenario or no loop"));
    }
    let runs = runs.max(1);
    let result = py.detach(|| cells(&entrants, &scens, &loops, runs, seed))?;
    if let Some(e) = failure.take() {
        return Err(e);
    }
    Ok(PyArenaData { result })
}

/// The entrants `compensators` names (each a registered compensator's name or a
/// Middleware class, whose failures go to `failure`); every arena compensator when none.
fn entrants_of(compensators: &[Bound<'_, PyAny>], failure: &Failure) -> PyResult<Vec<Entrant>> {
    let mut entrants = Vec::new();
    for c in compensators {
        if let Ok(name) = c.extract::<String>() {
            let kind: MiddlewareKind = name.parse().map_err(val_err)?;
            entrants.push(Entrant {
                name: kind.to_string(),
                kind,
                custom: None,
            });
        } else if c.is_callable() {
            let name = adapter::name_of(c);
            entrants.push(Entrant {
                custom: Some(adapter::custom(
                    name.clone(),
                    Source::Factory(c.clone().unbind()),
                    failure.clone(),
                )),
                name,
                kind: MiddlewareKind::NONE,
            });
        } else {
            return Err(PyTypeError::new_err(
                "compensators: each is a compensator's name or a Middleware class",
            ));
        }
    }
    if entrants.is_empty() {
        entrants = MiddlewareKind::all()
            .filter(|k| k.descriptor().arena)
            .map(|kind| Entrant {
                name: kind.to_string(),
                kind,
                custom: None,
            })
            .collect();
    }
    Ok(entrants)
}

/// Every cell (loop x scenario x entrant, `runs` seeds from `seed`) with each entrant's
/// own zero-delay J, paired with the best of its scenario: the result's JSON.
fn cells(
    entrants: &[Entrant],
    scens: &[(String, Scenario)],
    loops: &[LoopMode],
    runs: u64,
    seed: u64,
) -> PyResult<Value> {
    let mut no_delay = Scenario::default();
    no_delay.network.rtt = "none".parse().map_err(val_err)?;
    let none = Entrant {
        name: "none".into(),
        kind: MiddlewareKind::NONE,
        custom: None,
    };
    let zero = one(&no_delay, LoopMode::StopAndWait, &none, no_delay.seed)?;
    let zero_jobs: Vec<(usize, usize)> = (0..loops.len())
        .flat_map(|l| (0..entrants.len()).map(move |c| (l, c)))
        .collect();
    let zero_done = map(&zero_jobs, |&(l, c)| {
        one(&no_delay, loops[l], &entrants[c], no_delay.seed)
    })?;
    let jobs: Vec<(usize, usize, usize, u64)> = (0..loops.len())
        .flat_map(|l| {
            let (n, m) = (scens.len(), entrants.len());
            (0..n).flat_map(move |s| (0..m).flat_map(move |c| (0..runs).map(move |k| (l, s, c, k))))
        })
        .collect();
    let done = map(&jobs, |&(l, s, c, k)| {
        one(&scens[s].1, loops[l], &entrants[c], seed + k)
    })?;
    let mut cells: Vec<Cell> = Vec::new();
    for (i, &(l, s, c, k)) in jobs.iter().enumerate() {
        // Jobs run cell by cell, seeds innermost.
        if k == 0 {
            let z = zero_jobs.iter().position(|&j| j == (l, c));
            cells.push(Cell {
                compensator: entrants[c].name.clone(),
                scenario: scens[s].0.clone(),
                mode: "sim",
                lp: loops[l].to_string(),
                runs: Vec::new(),
                seeds: Vec::new(),
                zero_delay_j: z.map(|z| zero_done[z].j),
                paired: None,
            });
        }
        if let Some(cell) = cells.last_mut() {
            cell.runs.push(done[i]);
            cell.seeds.push(k);
        }
    }
    pair_with_best(&mut cells);
    Ok(json!({
        "zero_delay": {"rms_m": zero.rms, "j1": zero.j1, "j2_s": zero.j2},
        "cells": cells.iter().map(|c| c.json(zero.rms)).collect::<Vec<_>>(),
        "seeds": [seed, seed + runs - 1],
    }))
}

/// The table of `result`'s cells (the columns of `lab arena`'s table, less the real runs).
fn markdown(result: &Value) -> String {
    let mut md = String::from(
        "| loop | scenario | compensator | runs | completion | J mean [95 % CI] | own zero-delay J | J - best's, paired [95 % CI] | verdict | J p90 | RMS/RMS0 p50 | worst (mm) | pred. err. p50 (mm) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in result["cells"].as_array().map_or(&[][..], |v| v) {
        let vs = versus_best(c);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.1} % | {} {} | {} | {} | {} | {} | {} | {:.0} | {} |",
            c["loop"].as_str().unwrap_or(""),
            c["scenario"].as_str().unwrap_or(""),
            c["compensator"].as_str().unwrap_or(""),
            c["runs"],
            c["completion"].as_f64().unwrap_or(0.0) * 100.0,
            f(c, "j_mean", 3),
            ci(&c["j_ci95"]),
            f(c, "zero_delay_j", 3),
            vs,
            verdict(c),
            f(c, "j_p90", 3),
            f(c, "rms_ratio_p50", 2),
            c["worst_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
            f(c, "prediction_error_mm", 1),
        );
    }
    md
}
