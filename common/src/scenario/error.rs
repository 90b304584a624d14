//! [`ScenarioError`]: why a scenario was rejected, naming what the user wrote: the flag and
//! the key of a setting (both from [`FLAGS`], the one table of a setting's command-line
//! flag), the file a setting names, the scenario's text, or a direction's impairments.

use std::fmt;

/// Every validated scenario key and its command-line flag: the one place a flag's name is
/// spelled in the core (shell's command line defines the same flags; a test there checks
/// that each one here exists).
pub const FLAGS: &[(&str, &str)] = &[
    ("plant.period", "--period"),
    ("plant.weights", "--weights"),
    ("path", "--path"),
    ("robot", "--robot"),
    ("controller.nte_window", "--nte-window"),
    ("controller.max_sessions", "--max-sessions"),
    ("controller.playout_delay", "--playout-delay"),
    ("controller.tracker.qc.beta", "--qc-beta"),
    ("controller.tracker.vp.k", "--vp-k"),
    ("network.extra_delay", "--extra-delay"),
    ("network.queue", "--queue"),
    ("controller.middleware", "--middleware"),
    ("controller", "--middleware"),
    ("plant.watchdog", "--watchdog"),
    ("plant.resend_initial", "--resend-initial"),
    ("plant.max_time", "--max-time"),
    ("goal_radius", "--goal-radius"),
    ("controller.epsilon", "--epsilon"),
    ("controller.k_max", "--k-max"),
    ("controller.session_idle", "--session-idle"),
    ("controller.cpu_budget", "--cpu-budget"),
    (
        "controller.max_sessions_per_source",
        "--max-sessions-per-source",
    ),
    ("controller.source_rate", "--source-rate"),
    ("controller.speed_tolerance", "--speed-tolerance"),
    ("controller.tracker.qc.alpha", "--alpha"),
    ("controller.tracker.qc.d_max", "--qc-d-max"),
    ("controller.tracker.qc.d_min", "--qc-d-min"),
    ("controller.tracker.pp.d0", "--pp-d0"),
    ("controller.tracker.pp.speed", "--pp-speed"),
    ("controller.tracker.vp.d0", "--vp-d0"),
    ("controller.tracker.vp.speed", "--vp-speed"),
    ("network.rtt", "--rtt"),
];

/// The command-line flag of scenario key `key` (`controller.epsilon` -> `--epsilon`).
pub fn flag_of(key: &str) -> Option<&'static str> {
    FLAGS.iter().find(|(k, _)| *k == key).map(|(_, f)| *f)
}

/// A scenario setting that failed validation, or a file or text of the scenario that did
/// not parse. Every message names the command-line flag and the scenario key, or the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// A setting's value is invalid: `--flag (key): why`.
    #[error("{} ({key}): {msg}", flag_of(key).unwrap_or("--?"))]
    Setting { key: &'static str, msg: String },
    /// A file the scenario names (the path, the robot, the key, the RTT law) could not be
    /// read or parsed: `--flag FILE: why`.
    #[error("{what}: {msg}")]
    File { what: String, msg: String },
    /// The scenario's TOML text (its syntax, an unknown key), with the line.
    #[error("{0}")]
    Text(String),
    /// A direction's impairments (the message names the flag).
    #[error("{0}")]
    Impairment(String),
}

impl ScenarioError {
    /// A file error: `what` names the flag and the file.
    pub fn file(what: impl fmt::Display, msg: impl fmt::Display) -> Self {
        Self::File {
            what: what.to_string(),
            msg: msg.to_string(),
        }
    }

    /// The scenario key of a setting error.
    pub fn key(&self) -> Option<&'static str> {
        match self {
            Self::Setting { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// A setting error for `key` (which must be in [`FLAGS`]).
pub(crate) fn setting(key: &'static str, msg: impl fmt::Display) -> ScenarioError {
    debug_assert!(flag_of(key).is_some(), "{key} has no flag in FLAGS");
    ScenarioError::Setting {
        key,
        msg: msg.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_flag_and_the_key() {
        let e = setting("controller.epsilon", "-1 must be a positive number");
        assert_eq!(
            e.to_string(),
            "--epsilon (controller.epsilon): -1 must be a positive number"
        );
        assert_eq!(e.key(), Some("controller.epsilon"));
        let keys: Vec<&str> = FLAGS.iter().map(|(k, _)| *k).collect();
        let mut unique = keys.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), keys.len(), "a key twice in FLAGS");
        assert!(FLAGS.iter().all(|(_, f)| f.starts_with("--")));
    }
}
