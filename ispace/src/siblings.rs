//! Keeping the sibling binaries built when `ispace` itself is started by `cargo run`.
//!
//! `cargo run --bin ispace` builds only `ispace`; the `plant`, `controller` and
//! `netem-proxy` binaries `ispace run` starts live beside it in the same target folder.
//! When cargo started us (it sets `CARGO`), `ispace run` asks it to build them in our own
//! profile first, so the README's one command works on a fresh clone and never runs a
//! stale sibling. `ispace sim` and `ispace lab` start no process and skip this.

use anyhow::{bail, Context};

pub const SIBLINGS: [&str; 3] = ["plant", "controller", "netem-proxy"];

pub fn ensure_built() -> anyhow::Result<()> {
    let Ok(cargo) = std::env::var("CARGO") else {
        return Ok(());
    };
    if std::env::var_os("CARGO_MANIFEST_DIR").is_none() {
        return Ok(());
    }
    let exe = std::env::current_exe().context("locating the ispace executable")?;
    let profile = exe
        .parent()
        .and_then(|d| d.file_name())
        .and_then(|n| n.to_str())
        .unwrap_or("debug")
        .to_string();
    let mut cmd = std::process::Command::new(cargo);
    cmd.arg("build").arg("--quiet");
    match profile.as_str() {
        "debug" => {}
        "release" => {
            cmd.arg("--release");
        }
        other => {
            cmd.args(["--profile", other]);
        }
    }
    for s in SIBLINGS {
        cmd.args(["-p", s]);
    }
    let status = cmd
        .status()
        .context("running cargo build for the sibling binaries")?;
    if !status.success() {
        bail!("building the sibling binaries failed ({status})");
    }
    Ok(())
}
