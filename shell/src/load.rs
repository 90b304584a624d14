//! Loading user-given files into core types, with errors that name the file.

use crate::exit::config_err;
use common::path::Path;
use common::ugv::UgvParams;

/// `--path`: a builtin name (`ispace`, `turn90`, `halfcircle`, optionally as `builtin:NAME`)
/// or a path file (`.toml` segments or `.csv` polyline, see docs/PATHS.md).
pub fn path(spec: &str) -> anyhow::Result<Path> {
    let name = spec.strip_prefix("builtin:").unwrap_or(spec);
    if let Ok(p) = Path::builtin(name) {
        return Ok(p);
    }
    if spec.starts_with("builtin:") {
        return Path::builtin(name).map_err(|e| config_err("--path", e));
    }
    let file = spec.strip_prefix("file:").unwrap_or(spec);
    let text = std::fs::read_to_string(file).map_err(|e| {
        config_err(
            format!("--path {file}: not a builtin path and unreadable"),
            e,
        )
    })?;
    let stem = std::path::Path::new(file)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(file);
    Path::parse(stem, &text).map_err(|e| config_err(format!("--path {file}"), e))
}

/// `--robot`: builtin `ana2` or a robot TOML file.
pub fn robot(spec: Option<&str>) -> anyhow::Result<UgvParams> {
    match spec {
        None | Some("ana2") | Some("builtin:ana2") => Ok(UgvParams::ana2()),
        Some(file) => {
            let text = std::fs::read_to_string(file)
                .map_err(|e| config_err(format!("--robot {file}"), e))?;
            UgvParams::from_toml_str(&text).map_err(|e| config_err(format!("--robot {file}"), e))
        }
    }
}

/// `--rtt` with `--seed` and `--extra-delay`: an RTT model, reading `hist:`/`trace:` files.
pub fn rtt_model(spec: &str, seed: u64, extra_delay: f64) -> anyhow::Result<common::rtt::RttModel> {
    use common::rtt::{RttModel, RttSpec};
    let parsed = RttSpec::parse(spec).map_err(|e| config_err("--rtt", e))?;
    let text = match parsed.file() {
        Some(file) => Some(
            std::fs::read_to_string(file)
                .map_err(|e| config_err(format!("--rtt {spec}: cannot read {file}"), e))?,
        ),
        None => None,
    };
    RttModel::new(&parsed, text.as_deref(), seed, extra_delay)
        .map_err(|e| config_err(format!("--rtt {spec}"), e))
}

/// `--key-file`: the shared HMAC key (the file's bytes, surrounding whitespace ignored, at
/// least 16 bytes; e.g. `head -c 32 /dev/urandom | base64 > ispace.key`).
pub fn key(file: &std::path::Path) -> anyhow::Result<std::sync::Arc<common::auth::Key>> {
    let what = format!("--key-file {}", file.display());
    let bytes = std::fs::read(file).map_err(|e| config_err(&what, e))?;
    let key = common::auth::Key::from_file_bytes(&bytes).map_err(|e| config_err(&what, e))?;
    Ok(std::sync::Arc::new(key))
}

/// [`resolve`] for the plant or the controller: every file but the RTT law's.
pub fn resolve_endpoint(
    scenario: common::scenario::Scenario,
) -> anyhow::Result<common::scenario::Resolved> {
    let mut read = |name: &str| std::fs::read(name).map_err(|e| e.to_string());
    common::scenario::Resolved::endpoint(scenario, &mut read).map_err(|e| config_err("scenario", e))
}

/// The network of `scenario` (reading only its RTT law's file).
pub fn network(
    scenario: &common::scenario::Scenario,
) -> anyhow::Result<common::scenario::NetworkConfig> {
    let mut read = |name: &str| std::fs::read(name).map_err(|e| e.to_string());
    common::scenario::NetworkConfig::from_scenario(scenario, &mut read)
        .map_err(|e| config_err("scenario", e))
}

/// Read the files `scenario` names (path, robot, key, RTT law) and derive every role's
/// configuration from it; a bad setting or file is a configuration error (exit code 2).
pub fn resolve(scenario: common::scenario::Scenario) -> anyhow::Result<common::scenario::Resolved> {
    let mut read = |name: &str| std::fs::read(name).map_err(|e| e.to_string());
    common::scenario::Resolved::new(scenario, &mut read).map_err(|e| config_err("scenario", e))
}
