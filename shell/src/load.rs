//! Loading user-given files into core types, with errors that name the file.

use crate::exit::config_err;
use common::scenario::{NetworkConfig, Resolved, Scenario};

/// The file system, as the scenario's loaders read it (`common::scenario`, which parses
/// paths, robots, keys and RTT laws, never touches it itself).
fn read(name: &str) -> Result<Vec<u8>, String> {
    std::fs::read(name).map_err(|e| e.to_string())
}

/// [`resolve`] for the plant or the controller: every file but the RTT law's.
pub fn resolve_endpoint(scenario: Scenario) -> anyhow::Result<Resolved> {
    Resolved::endpoint(scenario, &mut read).map_err(|e| config_err("scenario", e))
}

/// The network of `scenario` (reading only its RTT law's file).
pub fn network(scenario: &Scenario) -> anyhow::Result<NetworkConfig> {
    NetworkConfig::from_scenario(scenario, &mut read).map_err(|e| config_err("scenario", e))
}

/// Read the files `scenario` names (path, robot, key, RTT law) and derive every role's
/// configuration from it; a bad setting or file is a configuration error (exit code 2).
pub fn resolve(scenario: Scenario) -> anyhow::Result<Resolved> {
    Resolved::new(scenario, &mut read).map_err(|e| config_err("scenario", e))
}
