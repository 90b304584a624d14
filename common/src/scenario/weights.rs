//! J's weights when the scenario sets none (`plant.weights`, `--weights`): normalised, as
//! the dissertation normalises them, on the no-delay run of the same path, so that run
//! scores `J = 1` in equal halves (`docs/EXPERIMENTS.md`, "Costs normalised per path").
//!
//! The builtin `ispace` path keeps its published weights ([`DEFAULT_WEIGHTS`], derived
//! from exactly that run). Any other path's baseline is the default scenario on that path
//! ([`Resolved::weights_baseline`]: the Chapter V QC tracker, the Ana2 robot, T = 10 ms,
//! the default goal radius, no delay and no middleware). Nothing here runs it: the caller
//! runs it in virtual time (`crate::baseline::weights`) and hands its summary to
//! [`Weights::normalised_on`], so every process that needs the weights (plant, `ispace
//! sim`, the lab's threads) computes the same ones, from one explicit input.

use super::{MiddlewareKind, Resolved, Scenario};
use crate::cost::CostWeights;
use crate::path::Path;
use crate::plant_core::{PlantSummary, DEFAULT_WEIGHTS};
use crate::ugv::UgvParams;

/// Where the weights of a run come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightsSource {
    /// Set by the scenario (`plant.weights`, `--weights`).
    Set,
    /// The builtin `ispace` path's published weights.
    Builtin,
    /// Normalised on this path's own no-delay run.
    PathBaseline,
    /// This path's no-delay run gives no usable baseline (it misses the goal, or its J1
    /// or J2 is 0): the builtin path's weights.
    Fallback,
}

impl WeightsSource {
    /// For the result table and `summary.json`.
    pub fn describe(&self) -> &'static str {
        match self {
            Self::Set => "set by --weights / plant.weights",
            Self::Builtin => "the builtin ispace path's, normalised on its no-delay run",
            Self::PathBaseline => "normalised on this path's no-delay run",
            Self::Fallback => {
                "the builtin ispace path's (this path's no-delay run is no usable baseline)"
            }
        }
    }
}

/// J's weights and where they come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    pub cost: CostWeights,
    pub source: WeightsSource,
}

impl Weights {
    /// The weights normalised on a baseline run's summary (`Resolved::weights_baseline`),
    /// or the builtin path's when it is no usable baseline.
    pub fn normalised_on(baseline: &PlantSummary) -> Self {
        let s = baseline;
        if s.reached_goal && s.j1 > 0.0 && s.j2 > 0.0 {
            Self {
                cost: CostWeights::normalised_to(s.j1, s.j2),
                source: WeightsSource::PathBaseline,
            }
        } else {
            Self {
                cost: DEFAULT_WEIGHTS,
                source: WeightsSource::Fallback,
            }
        }
    }
}

impl Resolved {
    /// J's weights when they need no baseline run: the scenario's own, or the builtin
    /// path's. `None`: they are normalised on [`Resolved::weights_baseline`]'s run.
    pub fn known_weights(&self) -> Option<Weights> {
        if let Some(cost) = self.scenario.plant.weights {
            return Some(Weights {
                cost,
                source: WeightsSource::Set,
            });
        }
        is_builtin_ispace(&self.path).then_some(Weights {
            cost: DEFAULT_WEIGHTS,
            source: WeightsSource::Builtin,
        })
    }

    /// The run this scenario's weights are normalised on: the default scenario on its
    /// path with no delay and no middleware (its own weights are any: only its J1 and J2
    /// count, through [`Weights::normalised_on`]).
    pub fn weights_baseline(&self) -> Resolved {
        let mut scenario = Scenario::default();
        scenario.controller.middleware = MiddlewareKind::NONE;
        scenario.plant.weights = Some(DEFAULT_WEIGHTS);
        Resolved::with_files(scenario, self.path.clone(), UgvParams::ana2())
    }
}

/// Whether `path` is the builtin `ispace` path, segment for segment.
fn is_builtin_ispace(path: &Path) -> bool {
    let builtin = Path::builtin("ispace").expect("builtin");
    path.name() == builtin.name() && format!("{path:?}") == format!("{builtin:?}")
}
