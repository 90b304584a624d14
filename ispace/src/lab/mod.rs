//! `ispace lab`: one subcommand per study of the dissertation. Each runs the `common`
//! cores in virtual time (through [`crate::sim::simulate`]) or evaluates the pure analyses
//! of `common::analysis`, spreads the runs over all cores ([`pool`]), shows a progress
//! bar on stderr, and writes CSV, SVG figures and a markdown summary into `--out`.
//! Everything is seeded: the same command writes the same files.

pub mod arena;
pub mod compare;
pub mod fig;
pub mod fp_sweep;
pub mod gain_table;
pub mod lookahead;
pub mod pool;
pub mod sensitivity;
pub mod speed;
pub mod tune;
pub mod tune_qc;

use clap::{Args, Parser, Subcommand};
use common::scenario::{Resolved, Scenario};
use shell::cli::ScenarioArgs;
use shell::exit::config_err;
use std::path::{Path as FsPath, PathBuf};

/// Options every study takes.
#[derive(Args, Debug, Clone)]
pub struct Common {
    /// Output folder (default out/lab-<study>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// First seed of the delay model; studies with several seeds use seed, seed+1, ...
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl Common {
    pub fn out_dir(&self, study: &str) -> anyhow::Result<PathBuf> {
        let out = self
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join(format!("lab-{study}")));
        std::fs::create_dir_all(&out)
            .map_err(|e| config_err(format!("--out {}", out.display()), e))?;
        Ok(out)
    }

    pub fn threads(&self) -> usize {
        self.threads
            .filter(|n| *n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()))
    }
}

#[derive(Subcommand, Debug)]
pub enum LabCmd {
    /// Every delay compensator (the literature's baselines included) on five delay
    /// scenarios, seeded virtual-time runs and real-UDP runs (docs/ARENA.md).
    Arena(arena::Args),
    /// Chapter V: Sets A, A+0.35 s, B and C (and the improved middleware) in one table,
    /// with the four-panel figure of every run.
    Compare(compare::Args),
    /// Chapter IV: J1, J2 on turn90 over chassis mass, motor constant and RTT, with and
    /// without FP.
    FpSweep(fp_sweep::Args),
    /// Chapter IV: T_UGV over M and K_m; the fp-sweep over (T_UGV, tau) as contours.
    ResponseTime(fp_sweep::RtArgs),
    /// Chapter III: the swept-area cost J and its sensitivities.
    Sensitivity(sensitivity::Args),
    /// Chapter II: Accumulated-Effect look-ahead tuning for QC and PP.
    Tune(tune::Args),
    /// The GS gain tables K_new(kappa, tau) and their 1-D variants.
    GainTable(gain_table::Args),
    /// Simulator speed (simulated s per wall s) beside the plant model alone.
    Speed(speed::Args),
}

pub fn main(cmd: LabCmd) -> anyhow::Result<()> {
    match cmd {
        LabCmd::Arena(a) => arena::main(a),
        LabCmd::Compare(a) => compare::main(a),
        LabCmd::FpSweep(a) => fp_sweep::main(a),
        LabCmd::ResponseTime(a) => fp_sweep::response_main(a),
        LabCmd::Sensitivity(a) => sensitivity::main(a),
        LabCmd::Tune(a) => tune::main(a),
        LabCmd::GainTable(a) => gain_table::main(a),
        LabCmd::Speed(a) => speed::main(a),
    }
}

#[derive(Parser)]
struct PatchCli {
    #[command(flatten)]
    scenario: ScenarioArgs,
}

/// Flags of `ispace sim` a user gave a study (`--sim-args`), parsed once.
pub fn flags(patch: &[String]) -> anyhow::Result<ScenarioArgs> {
    let argv = std::iter::once("sim".to_string()).chain(patch.iter().cloned());
    let cli = PatchCli::try_parse_from(argv).map_err(|e| {
        config_err(
            "lab",
            e.to_string().lines().next().unwrap_or("").to_string(),
        )
    })?;
    Ok(cli.scenario)
}

/// The scenario `ispace sim` runs with the flags `patch`: the tests' account of what a
/// study's value must equal.
#[cfg(test)]
pub fn scenario(patch: &[String]) -> anyhow::Result<Scenario> {
    flags(patch)?.scenario()
}

/// A lab run built as a value: the scenario of `user`'s `--scenario` file (or the default
/// one), `patch` applied to it, then every flag of `user` (so the user's flags override
/// the study's settings, as they do a file's), validated.
pub fn patched(user: &ScenarioArgs, patch: impl FnOnce(&mut Scenario)) -> anyhow::Result<Scenario> {
    let base = ScenarioArgs {
        scenario: user.scenario.clone(),
        ..ScenarioArgs::default()
    };
    let mut s = base.scenario()?;
    patch(&mut s);
    user.apply(&mut s);
    s.validate().map_err(|e| config_err("scenario", e))?;
    Ok(s)
}

/// A scenario with its files read.
pub fn resolve(s: Scenario) -> anyhow::Result<Resolved> {
    shell::load::resolve(s)
}

/// Write the scenario of a reported row as `dir/scenarios/<name>.toml`, so the row can be
/// run alone (`ispace sim --scenario FILE`, `ispace run --scenario FILE`).
pub fn write_scenario(dir: &FsPath, name: &str, s: &Scenario) -> anyhow::Result<PathBuf> {
    let sub = dir.join("scenarios");
    std::fs::create_dir_all(&sub)
        .map_err(|e| anyhow::anyhow!("creating {}: {e}", sub.display()))?;
    let mut s = s.clone();
    crate::run::absolute_files(&mut s);
    let p = sub.join(format!("{name}.toml"));
    shell::out::write(&p, s.to_toml())
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))?;
    Ok(p)
}

/// Print to stdout; a closed pipe (`| head`) ends the output quietly ([`crate::out`]).
pub fn print(text: &str) -> std::io::Result<()> {
    crate::out::print(text)
}

/// Write `text` to `dir/name`.
pub fn write(dir: &FsPath, name: &str, text: &str) -> anyhow::Result<()> {
    let p = dir.join(name);
    shell::out::write(&p, text).map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))
}

/// Parse a comma-separated list of numbers, or `lo:hi:n` (n evenly spaced values).
pub fn parse_list(name: &str, s: &str) -> anyhow::Result<Vec<f64>> {
    let bad = |m: String| config_err(name, m);
    let parts: Vec<&str> = s.split(':').collect();
    let out: Vec<f64> = if parts.len() == 3 {
        let lo: f64 = parts[0]
            .trim()
            .parse()
            .map_err(|_| bad(format!("bad `{s}`")))?;
        let hi: f64 = parts[1]
            .trim()
            .parse()
            .map_err(|_| bad(format!("bad `{s}`")))?;
        let n: usize = parts[2]
            .trim()
            .parse()
            .map_err(|_| bad(format!("bad `{s}`")))?;
        if !(1..=10_000).contains(&n) {
            return Err(bad(format!("`{s}`: n must be in 1..=10000")));
        }
        (0..n)
            .map(|i| {
                if n == 1 {
                    lo
                } else {
                    lo + (hi - lo) * i as f64 / (n - 1) as f64
                }
            })
            .collect()
    } else {
        s.split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad(format!("`{s}` (want numbers a,b,c or lo:hi:n)")))?
    };
    // Round away float noise from lo:hi:n (0.6000000000000001 -> 0.6).
    let out: Vec<f64> = out
        .into_iter()
        .map(|v| {
            if v == 0.0 {
                0.0
            } else {
                format!("{v:.12e}").parse().unwrap_or(v)
            }
        })
        .collect();
    if out.is_empty() || out.iter().any(|v| !v.is_finite()) {
        return Err(bad(format!("`{s}` (want finite numbers)")));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_parse() {
        assert_eq!(parse_list("x", "1,2.5").unwrap(), vec![1.0, 2.5]);
        assert_eq!(parse_list("x", "0:1:3").unwrap(), vec![0.0, 0.5, 1.0]);
        for (s, want) in [
            ("a", "x: `a` (want numbers a,b,c or lo:hi:n)"),
            ("0:1:0", "x: `0:1:0`: n must be in 1..=10000"),
        ] {
            let e = parse_list("x", s).unwrap_err();
            assert!(
                e.downcast_ref::<shell::exit::ConfigError>().is_some(),
                "{e}"
            );
            assert_eq!(e.to_string(), want);
        }
    }

    #[test]
    fn patches_apply_onto_the_default_scenario() {
        let a = scenario(&["--middleware".into(), "none".into()]).unwrap();
        assert_eq!(a.network.rtt, common::rtt::RttSpec::BuiltinIspace);
        assert_eq!(
            a.controller.middleware,
            common::scenario::MiddlewareKind::NONE
        );
        let e = scenario(&["--bogus".into()]).unwrap_err();
        assert!(
            format!("{e:#}").contains("unexpected argument '--bogus'"),
            "{e:#}"
        );
    }
}
