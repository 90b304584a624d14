//! `ispace sim`: the same run as `ispace run`, in virtual time. The plant and controller
//! cores are the ones the binaries run (`common::plant_core`, `common::controller_core`);
//! the network is the proxy's own core (`common::proxy_core::ProxyCore`: its delay law with
//! `common::rtt::RttPairing`, its impairments from the same `--loss`, `--gilbert`, ...
//! flags netem-proxy takes) driven by `common::sim::run_loop_net`. Deterministic for a seed.

use crate::run::RunArgs;
use anyhow::Context;
use common::controller_core::{ControllerConfig, ControllerCore, ControllerCounters};
use common::plant_core::{PlantConfig, PlantCore, PlantSummary, TrajectoryRow};
use common::proxy_core::{ProxyCore, ProxyCoreConfig};
use common::rtt::{Dir, ImpairCounts, NetworkDrops, RttPairing, SplitPolicy};
use common::ugv::UgvParams;
use serde_json::{json, Value};
use shell::exit::config_err;
use std::io::Write;

/// What one virtual-time run produced.
pub struct SimOutcome {
    pub summary: PlantSummary,
    pub controller: ControllerCounters,
    /// What the simulated network dropped, by reason: `[up, down]`.
    pub net_drops: [NetworkDrops; 2],
    /// Duplicated, corrupted and FIFO-held datagrams: `[up, down]`.
    pub net_counts: [ImpairCounts; 2],
    /// Wall time of the loop alone (s).
    pub wall_s: f64,
}

/// Run `args` in virtual time; `robot` overrides `--robot` for the plant (and the
/// controller's model), as the lab's robot sweeps need. Every ground-truth row goes to
/// `on_row`. No files are written.
pub fn simulate(
    args: &RunArgs,
    robot: Option<&UgvParams>,
    on_row: impl FnMut(&TrajectoryRow),
) -> anyhow::Result<SimOutcome> {
    simulate_with(args, robot, |_| {}, on_row)
}

/// [`simulate`], with `configure` applied to the controller's configuration built from
/// `args` before the run (for what no flag sets, e.g. the lab's QC `d_min` and `beta`).
pub fn simulate_with(
    args: &RunArgs,
    robot: Option<&UgvParams>,
    configure: impl FnOnce(&mut ControllerConfig),
    on_row: impl FnMut(&TrajectoryRow),
) -> anyhow::Result<SimOutcome> {
    let mut ctrl_cfg = args.ctrl.build()?;
    configure(&mut ctrl_cfg);
    let robot = match robot {
        Some(r) => r.clone(),
        None => shell::load::robot(args.ctrl.robot.as_deref())?,
    };
    if ctrl_cfg.gsm.robot.is_some() {
        ctrl_cfg.gsm.robot = Some(robot.clone());
    }
    let path = (*ctrl_cfg.path).clone();
    let model = shell::load::rtt_model(&args.rtt, args.seed, args.extra_delay)?;
    let split = SplitPolicy::parse(&args.split).map_err(|e| config_err("--split", e))?;
    let impair = args.impairments()?;
    let plant_cfg = PlantConfig {
        period: args.period,
        max_time: args.max_time,
        rto_initial: args.resend_initial,
        goal_radius: args.ctrl.goal_radius,
        noise_seed: args.noise.then_some(args.seed),
        ..PlantConfig::default()
    };
    let mut plant = PlantCore::new(plant_cfg, robot, path);
    let mut controller: ControllerCore<u32> = ControllerCore::new(ctrl_cfg);
    let pairing = RttPairing::new(model, split);
    let mut net = ProxyCore::new(ProxyCoreConfig::default(), impair, pairing);
    let wall = std::time::Instant::now();
    let net_drops = common::sim::run_loop_net(&mut plant, &mut controller, &mut net, on_row);
    let wall_s = wall.elapsed().as_secs_f64();
    let mut summary = plant.summary();
    summary.middleware = args.ctrl.middleware.clone();
    summary.rtt_model = args.rtt_label();
    Ok(SimOutcome {
        summary,
        controller: controller.counters().clone(),
        net_drops,
        net_counts: [net.impair_counts(Dir::Up), net.impair_counts(Dir::Down)],
        wall_s,
    })
}

pub fn main(args: RunArgs) -> anyhow::Result<()> {
    args.validate()?;
    let out = args.out_dir("-sim");
    std::fs::create_dir_all(&out).map_err(|e| config_err(format!("--out {}", out.display()), e))?;
    let csv_path = out.join("trajectory.csv");
    let mut csv = std::io::BufWriter::new(
        std::fs::File::create(&csv_path)
            .with_context(|| format!("creating {}", csv_path.display()))?,
    );
    writeln!(csv, "{}", TrajectoryRow::CSV_HEADER)?;
    let mut write_err = None;
    let outcome = simulate(&args, None, |row| {
        if let Err(e) = writeln!(csv, "{}", row.to_csv()) {
            write_err.get_or_insert(e);
        }
    })?;
    if let Some(e) = write_err {
        return Err(e).context("writing trajectory.csv");
    }
    csv.flush()?;
    let SimOutcome {
        summary,
        controller,
        net_drops,
        net_counts,
        wall_s,
    } = outcome;
    let mut v: Value = serde_json::to_value(&summary)?;
    if let Value::Object(m) = &mut v {
        m.insert("mode".into(), json!("sim"));
        m.insert("wall_s".into(), json!(wall_s));
        m.insert("speedup".into(), json!(summary.j2 / wall_s.max(1e-9)));
        m.insert("controller".into(), serde_json::to_value(&controller)?);
        if !args.impair_args().is_empty() {
            // The simulated proxy's counts, keyed as netem-proxy's report keys them.
            let dir = |i: usize| {
                let c: ImpairCounts = net_counts[i];
                json!({"dropped": net_drops[i], "duplicated": c.duplicated,
                       "corrupted": c.corrupted, "fifo_held": c.fifo_held})
            };
            m.insert("network".into(), json!({"up": dir(0), "down": dir(1)}));
        }
    }
    crate::report::finish(&args, &out, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lab::run_args;

    fn sim(argv: &[&str]) -> SimOutcome {
        let argv: Vec<String> = argv.iter().map(|s| s.to_string()).collect();
        simulate(&run_args(&argv).unwrap(), None, |_| {}).unwrap()
    }

    #[test]
    fn five_percent_loss_completes_counts_drops_and_is_bit_identical() {
        let a = sim(&["--loss", "0.05", "--seed", "4"]);
        assert!(a.summary.reached_goal, "{:?}", a.summary);
        let lost = a.net_drops[0].0["loss"] + a.net_drops[1].0["loss"];
        assert!(lost > 0, "{:?}", a.net_drops);
        assert_eq!(a.net_drops[0].total() + a.net_drops[1].total(), lost);
        assert!(a.summary.resends > 0);
        let b = sim(&["--loss", "0.05", "--seed", "4"]);
        assert_eq!(a.summary.j.to_bits(), b.summary.j.to_bits());
        assert_eq!(a.net_drops, b.net_drops);
        let clean = sim(&["--seed", "4"]);
        assert!(clean.net_drops.iter().all(|d| d.total() == 0));
        assert_ne!(a.summary.j.to_bits(), clean.summary.j.to_bits());
    }

    #[test]
    fn per_direction_and_rate_flags_reach_the_simulated_network() {
        let o = sim(&[
            "--gilbert-up",
            "0.05,0.3",
            "--duplicate-down",
            "0.2",
            "--rate",
            "1000",
            "--rate-queue",
            "1",
        ]);
        assert!(o.net_drops[0].0["burst_loss"] > 0, "{:?}", o.net_drops);
        assert!(!o.net_drops[1].0.contains_key("burst_loss"));
        assert!(o.net_counts[1].duplicated > 0 && o.net_counts[0].duplicated == 0);
        let bad = run_args(&["--loss-down".into(), "2".into()]).unwrap();
        let e = simulate(&bad, None, |_| {}).err().unwrap().to_string();
        assert!(e.contains("--loss-down"), "{e}");
    }

    #[test]
    fn the_initial_resend_timeout_is_the_flag() {
        // The first sample's RTT under iSpace delay + 0.35 s is about 0.6 s: a 0.1 s initial
        // timeout resends before it is answered, the default 1 s does not.
        let quick = sim(&["--extra-delay", "0.35", "--resend-initial", "0.1"]);
        let default = sim(&["--extra-delay", "0.35"]);
        assert!(quick.summary.reached_goal && default.summary.reached_goal);
        assert!(quick.summary.resends > 0, "{:?}", quick.summary);
        assert_eq!(default.summary.resends, 0, "{:?}", default.summary);
        let bad = run_args(&["--resend-initial".into(), "0".into()]).unwrap();
        assert!(bad.validate().is_err());
    }
}
