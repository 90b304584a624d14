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
    ("key_file", "--key-file"),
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
    /// read or parsed: `--flag FILE: why` (the setting's `key`; no `file` for a builtin
    /// name that is not one).
    #[error("{}{}: {msg}", flag_of(key).unwrap_or("--?"), file.as_deref().map(|f| format!(" {f}")).unwrap_or_default())]
    File {
        key: &'static str,
        file: Option<String>,
        msg: String,
    },
    /// The scenario's TOML text (its syntax, an unknown key), with the line.
    #[error("{0}")]
    Text(String),
    /// A direction's impairments: the flags and the key by the rule of their setting.
    #[error("{0}")]
    Impairment(#[from] crate::rtt::ImpairmentError),
}

impl ScenarioError {
    /// A file error: the file `file` the setting `key` (which must be in [`FLAGS`]) names.
    pub fn file(key: &'static str, file: impl fmt::Display, msg: impl fmt::Display) -> Self {
        debug_assert!(flag_of(key).is_some(), "{key} has no flag in FLAGS");
        Self::File {
            key,
            file: Some(file.to_string()),
            msg: msg.to_string(),
        }
    }

    /// A file error of the setting `key` naming no file (a builtin name that is not one).
    pub fn unnamed_file(key: &'static str, msg: impl fmt::Display) -> Self {
        debug_assert!(flag_of(key).is_some(), "{key} has no flag in FLAGS");
        Self::File {
            key,
            file: None,
            msg: msg.to_string(),
        }
    }

    /// The scenario key of a setting or a file error (an impairment's is
    /// [`crate::rtt::ImpairmentError::key`]).
    pub fn key(&self) -> Option<&'static str> {
        match self {
            Self::Setting { key, .. } | Self::File { key, .. } => Some(key),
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

    #[test]
    fn file_and_impairment_errors_name_the_flag_and_the_key() {
        let e = ScenarioError::file("robot", "r.toml", "no such file");
        assert_eq!(e.to_string(), "--robot r.toml: no such file");
        assert_eq!(e.key(), Some("robot"));
        let e = ScenarioError::unnamed_file("path", "unknown builtin");
        assert_eq!(e.to_string(), "--path: unknown builtin");
        let bad = crate::rtt::DirImpairments {
            loss: 2.0,
            ..Default::default()
        };
        let e = ScenarioError::from(bad.validate_in(crate::rtt::Dir::Down).unwrap_err());
        assert_eq!(
            e.to_string(),
            "--loss/--loss-down (network.down.loss): 2 must be a probability in [0, 1]"
        );
        let ScenarioError::Impairment(i) = e else {
            panic!("not an impairment error")
        };
        assert_eq!(i.key(), "network.down.loss");
    }
}
