//! The no-delay baseline run J's weights are normalised on (`crate::scenario::Weights`),
//! run in virtual time by whoever needs the weights: [`weights`] runs it when the scenario
//! neither sets its weights nor runs the builtin path; [`WeightsMemo`] keeps the weights
//! of each path for a caller that runs many scenarios (the lab's studies), for as long as
//! that caller keeps it. There is no process-wide state.

use crate::controller_core::ControllerCore;
use crate::path::Path;
use crate::plant_core::PlantCore;
use crate::scenario::{Resolved, Weights};
use std::sync::Mutex;

/// J's weights of `resolved`'s runs: [`Resolved::known_weights`], or normalised on its
/// path's baseline run ([`Resolved::weights_baseline`]), which this runs in virtual time.
pub fn weights(resolved: &Resolved) -> Weights {
    resolved.known_weights().unwrap_or_else(|| run(resolved))
}

/// The baseline run of `resolved`'s path and the weights normalised on it.
fn run(resolved: &Resolved) -> Weights {
    let base = resolved.weights_baseline();
    let own = base.known_weights().expect("the baseline sets its weights");
    let mut plant = PlantCore::new(
        base.plant_config(&own),
        base.robot.clone(),
        (*base.path).clone(),
    );
    let mut controller: ControllerCore<u32> = ControllerCore::new(base.controller_config());
    crate::sim::run_loop(&mut plant, &mut controller, |_| Some(0.0), |_| {});
    Weights::normalised_on(&plant.summary())
}

/// The weights of every path one caller has run, each computed once ([`weights`]): the
/// memo is the caller's (shared by its threads), not the process's.
#[derive(Debug, Default)]
pub struct WeightsMemo {
    /// Each path by its whole text (`Debug`: name, start, segments), with its weights.
    paths: Mutex<Vec<(String, Weights)>>,
}

impl WeightsMemo {
    /// [`weights`] of `resolved`, from the memo when its path has been run before.
    pub fn weights(&self, resolved: &Resolved) -> Weights {
        if let Some(w) = resolved.known_weights() {
            return w;
        }
        let key = text(&resolved.path);
        if let Some(hit) = self.lock().iter().find(|(k, _)| *k == key) {
            return hit.1;
        }
        // Run outside the lock: threads may race to the same deterministic value.
        let w = run(resolved);
        let mut paths = self.lock();
        if !paths.iter().any(|(k, _)| *k == key) {
            paths.push((key, w));
        }
        w
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<(String, Weights)>> {
        // A thread that panicked holding the lock left a valid list.
        self.paths.lock().unwrap_or_else(|e| e.into_inner())
    }
}

fn text(path: &Path) -> String {
    format!("{path:?}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::CostWeights;
    use crate::middleware::MiddlewareKind;
    use crate::plant_core::DEFAULT_WEIGHTS;
    use crate::scenario::{Scenario, WeightsSource};

    fn resolved(path: &str) -> Resolved {
        let s = Scenario {
            path: path.into(),
            ..Default::default()
        };
        Resolved::new(s, &mut |f: &str| Err(format!("no file {f}"))).unwrap()
    }

    #[test]
    fn the_builtin_path_keeps_its_weights_and_others_score_one_on_their_baseline() {
        let builtin = weights(&resolved("ispace"));
        assert_eq!(builtin.cost, DEFAULT_WEIGHTS);
        assert_eq!(builtin.source, WeightsSource::Builtin);
        let turn = resolved("turn90");
        assert_eq!(turn.known_weights(), None);
        let w = weights(&turn);
        assert_eq!(w.source, WeightsSource::PathBaseline);
        // The memo gives the same value, computed once.
        let memo = WeightsMemo::default();
        assert_eq!(memo.weights(&turn), w);
        assert_eq!(memo.weights(&turn), w);
        assert_eq!(memo.paths.lock().unwrap().len(), 1);
        assert_eq!(memo.weights(&resolved("ispace")), builtin);
        assert_eq!(memo.paths.lock().unwrap().len(), 1);
        // The baseline run itself scores J = 1 in equal halves.
        let mut s = turn.scenario.clone();
        s.controller.middleware = MiddlewareKind::NONE;
        s.network.rtt = "none".parse().unwrap();
        let r = Resolved::new(s, &mut |f: &str| Err(format!("no file {f}"))).unwrap();
        let mut plant = PlantCore::new(r.plant_config(&w), r.robot.clone(), (*r.path).clone());
        let mut ctrl: ControllerCore<u32> = ControllerCore::new(r.controller_config());
        crate::sim::run_loop(&mut plant, &mut ctrl, |_| Some(0.0), |_| {});
        let sum = plant.summary();
        assert!((sum.j - 1.0).abs() < 1e-12, "{sum:?}");
        assert!((w.cost.w1 * sum.j1 - 0.5).abs() < 1e-12);
        // A scenario's own weights win.
        let mut set = resolved("turn90");
        let own = CostWeights { w1: 1.0, w2: 2.0 };
        set.scenario.plant.weights = Some(own);
        assert_eq!(
            weights(&set),
            Weights {
                cost: own,
                source: WeightsSource::Set
            }
        );
    }

    #[test]
    fn a_path_that_misses_the_goal_falls_back_to_the_builtin_weights() {
        let mut r = resolved("turn90");
        let mut bad = r.weights_baseline();
        // Too little time to arrive: no usable baseline.
        bad.scenario.plant.max_time = 0.5;
        let own = bad.known_weights().unwrap();
        let mut plant = PlantCore::new(
            bad.plant_config(&own),
            bad.robot.clone(),
            (*bad.path).clone(),
        );
        let mut ctrl: ControllerCore<u32> = ControllerCore::new(bad.controller_config());
        crate::sim::run_loop(&mut plant, &mut ctrl, |_| Some(0.0), |_| {});
        let w = Weights::normalised_on(&plant.summary());
        assert_eq!(w.source, WeightsSource::Fallback);
        assert_eq!(w.cost, DEFAULT_WEIGHTS);
        r.scenario.plant.weights = None;
        assert_eq!(r.known_weights(), None);
    }
}
