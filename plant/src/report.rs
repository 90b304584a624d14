//! [`SummaryFile`]: what `plant --summary-json` writes, typed for the writer (the plant's
//! `main`) and its readers (`ispace run`) alike. Its JSON is an object of the core's
//! summary keys, the outcome (`completed`, `reason`, `shell::outcome`), the process's
//! figures and the scenario.

use crate::ros2_robot::BridgeCounters;
use crate::PlantTiming;
use common::plant_core::PlantSummary;
use common::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// What only the plant process knows, beside its core's summary: the real-time figures,
/// its CPU and wall time, and the ROS 2 bridge's counters.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProcessFigures {
    #[serde(flatten)]
    pub timing: PlantTiming,
    /// CPU time (user + system) of the process (s).
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub cpu_s: f64,
    /// Wall time of the process (s).
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub wall_s: f64,
    /// The ROS 2 bridge's counters (a ROS 2 robot only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<BridgeCounters>,
}

/// `plant --summary-json` (the outcome's keys are added to its JSON by the writer, and
/// recomputed by a reader that needs them).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SummaryFile {
    #[serde(flatten)]
    pub summary: PlantSummary,
    #[serde(flatten)]
    pub process: ProcessFigures,
    /// The scenario this plant ran, as it understood it (not read back: a reader has its
    /// own).
    #[serde(skip_deserializing)]
    pub scenario: Scenario,
}
