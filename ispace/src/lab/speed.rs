//! `ispace lab speed`: how fast the virtual-time simulator runs, as a printout (a bench,
//! not a timed test). Single thread, each configuration repeated `--reps` times, median
//! reported. Baseline in the same run: the plant model alone (`Ugv::step` over the same
//! simulated time in 10 ms ticks, no controller, network or cost), so the ratio shows what
//! the loop around the physics costs.

use super::{patched, resolve, Common};
use crate::out::outln;
use common::rtt::RttSpec;
use common::scenario::{MiddlewareKind, Scenario};
use common::ugv::{Ugv, UgvParams};
use proto::geom::{Command, Pose};
use shell::cli::ScenarioArgs;
use std::time::Instant;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[command(flatten)]
    pub common: Common,
    /// Repetitions per configuration (median reported).
    #[arg(long, default_value_t = 20)]
    pub reps: usize,
}

/// A configuration: its label and its settings onto the default scenario.
type Config = (&'static str, fn(&mut Scenario));

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let reps = a.reps.clamp(1, 10_000);
    // Rows of `ispace lab compare` (Set A and A + 0.35 s).
    let configs: [Config; 4] = [
        ("Set A, no delay, no GSM", |s| {
            s.network.rtt = RttSpec::None;
            s.controller.middleware = MiddlewareKind::NONE;
        }),
        ("Set A, iSpace delay, GSM", |s| {
            s.controller.middleware = MiddlewareKind::GSM;
        }),
        ("Set A, iSpace delay, gsm+", |s| {
            s.controller.middleware = MiddlewareKind::GSM_PLUS;
        }),
        ("A+0.35 s, no GSM (long run)", |s| {
            s.controller.middleware = MiddlewareKind::NONE;
            s.network.extra_delay = 0.35;
        }),
    ];
    outln!("virtual-time simulator speed, 1 thread, median of {reps} runs (release build)")?;
    outln!(
        "| configuration | simulated s | wall ms per run | simulated s per wall s | plant-model-only baseline (sim s / wall s) | loop / model cost |"
    )?;
    outln!("|---|---|---|---|---|---|")?;
    for (label, config) in configs {
        let ra = resolve(patched(&ScenarioArgs::default(), |s| {
            config(s);
            s.seed = a.common.seed;
        })?)?;
        let weights = common::baseline::weights(&ra);
        let mut walls = Vec::new();
        let mut sim_s = 0.0;
        for _ in 0..reps {
            let t = Instant::now();
            let o = crate::sim::simulate(&ra, &weights, |_| {})?;
            walls.push(t.elapsed().as_secs_f64());
            sim_s = o.summary.j2;
        }
        // Baseline: the model alone over the same simulated time.
        let mut base = Vec::new();
        for _ in 0..reps {
            let mut ugv = Ugv::new(UgvParams::ana2(), Pose::default());
            let t = Instant::now();
            let ticks = (sim_s / 0.01).round() as usize;
            for k in 0..ticks {
                ugv.set_command(Command::new(0.2 + 0.1 * ((k / 25) % 2) as f64, 0.5));
                ugv.step(0.01);
            }
            std::hint::black_box(ugv.pose());
            base.push(t.elapsed().as_secs_f64());
        }
        let (w, b) = (median(walls), median(base));
        outln!(
            "| {label} | {sim_s:.2} | {:.2} | {:.0} | {:.0} | {:.2} |",
            w * 1e3,
            sim_s / w,
            sim_s / b,
            w / b
        )?;
    }
    Ok(())
}
