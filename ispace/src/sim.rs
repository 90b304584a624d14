//! `ispace sim`: the same run as `ispace run`, in virtual time. The plant and controller
//! cores are the ones the binaries run (`common::plant_core`, `common::controller_core`);
//! the network is the proxy's own core (`common::proxy_core::ProxyCore`: its delay law with
//! `common::rtt::RttPairing`, its impairments, from the scenario's network settings as
//! netem-proxy takes them) driven by `common::sim::run_loop_net`. Deterministic for a seed.

use crate::report::{ControllerPart, NetworkDir, NetworkPart, PlantPart, RunReport};
use crate::run::{Output, RunOptions};
use anyhow::Context;
use common::controller_core::ControllerCounters;
use common::decimal::round6;
use common::plant_core::{PlantSummary, TrajectoryRow};
use common::rtt::{Dir, ImpairCounts, NetworkDrops};
use common::scenario::{Resolved, Weights};
use recording::deferred::Deferred;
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
    /// The middleware's prediction errors at each command's landing (m; empty when it
    /// does not predict): `common::controller_core::Decision::prediction_error`.
    pub prediction_error: common::stats::Summary,
}

/// Run `scenario` in virtual time with J's `weights` (`common::baseline::weights` of it).
/// Every ground-truth row goes to `on_row`. No files are written.
pub fn simulate(
    scenario: &Resolved,
    weights: &Weights,
    on_row: impl FnMut(&TrajectoryRow),
) -> anyhow::Result<SimOutcome> {
    simulate_observed(scenario, weights, &mut common::sim::Rows(on_row))
}

/// [`simulate`], showing the run to `obs` as it goes (the network's applied delays too).
pub fn simulate_observed(
    scenario: &Resolved,
    weights: &Weights,
    obs: &mut impl common::sim::LoopObserver,
) -> anyhow::Result<SimOutcome> {
    let s = &scenario.scenario;
    let common::sim::VirtualCores {
        mut plant,
        mut controller,
        mut net,
    } = common::sim::virtual_cores(
        scenario,
        scenario.plant_config(weights),
        scenario.controller_config(),
    )
    .map_err(|e| config_err("scenario", e))?;
    let wall = std::time::Instant::now();
    let net_drops = common::sim::run_loop_observed(&mut plant, &mut controller, &mut net, obs);
    let wall_s = wall.elapsed().as_secs_f64();
    let mut summary = plant.summary();
    summary.middleware = s.controller.middleware.to_string();
    summary.rtt_model = s.network.rtt_label();
    Ok(SimOutcome {
        summary,
        controller: controller.counters().clone(),
        net_drops,
        net_counts: [net.impair_counts(Dir::Up), net.impair_counts(Dir::Down)],
        wall_s,
        prediction_error: controller.prediction_errors().summary(),
    })
}

pub fn main(args: RunOptions) -> anyhow::Result<()> {
    refuse_live(&args)?;
    let (resolved, out) = args.prepare("-sim")?;
    let weights = common::baseline::weights(&resolved);
    shell::sanity::warn(&resolved.scenario.plant, &resolved.network_config());
    let svg = args.writes(Output::Svg);
    let csv_path = out.join("trajectory.csv");
    let mut csv = open_csv(&args, &csv_path)?;
    // The plot's points, as the CSV's text gives them.
    let mut traj: Vec<[f64; 2]> = Vec::new();
    let mut write_err = None;
    let mut line = Vec::with_capacity(128);
    let mut on_row = |row: &TrajectoryRow| {
        if let Some(c) = csv.as_mut() {
            line.clear();
            row.push_csv(&mut line);
            line.push(b'\n');
            if let Err(e) = c.write_all(&line) {
                write_err.get_or_insert(e);
            }
        }
        let p = [round6(row.pose.x), round6(row.pose.y)];
        if svg && p.iter().all(|v| v.is_finite()) {
            traj.push(p);
        }
    };
    let mcap = out.join(crate::record::RUN_MCAP);
    let (outcome, recorded) = match args.writes(Output::Mcap) {
        true => {
            let mut rec = crate::record::start_virtual(&mcap, &resolved)?;
            rec.set_layout(args.layout());
            let plant_id = resolved.plant_config(&weights).plant_id;
            // The recording is encoded on a thread of its own, beside the run.
            let recording =
                |e| anyhow::Error::new(e).context(format!("recording {}", mcap.display()));
            let mut obs = Deferred::new(rec, plant_id, &mut on_row).map_err(recording)?;
            let outcome = simulate_observed(&resolved, &weights, &mut obs)?;
            let rec = obs.finish().map_err(recording)?;
            let recorded = rec
                .finish()
                .with_context(|| format!("writing {}", mcap.display()))?;
            (outcome, Some(recorded))
        }
        false => (simulate(&resolved, &weights, &mut on_row)?, None),
    };
    if let Some(e) = write_err {
        return Err(e).context("writing trajectory.csv");
    }
    if let Some(mut c) = csv {
        c.flush()?;
    }
    let SimOutcome {
        summary,
        controller,
        net_drops,
        net_counts,
        wall_s,
        ..
    } = outcome;
    let network = network_part(&resolved.scenario.network, &net_drops, &net_counts);
    let report = RunReport {
        controller: ControllerPart::Core(controller),
        network,
        wall_s: Some(wall_s),
        speedup: Some(summary.j2 / wall_s.max(1e-9)),
        recording: recorded.as_ref().map(crate::record::report),
        weights: weights.source.describe(),
        ..RunReport::new(
            "sim",
            PlantPart::of_core(summary),
            resolved.scenario.clone(),
            &out,
        )
    };
    crate::report::finish(&args, &resolved, &out, report, svg.then_some(traj))
}

/// `--live` and `--live-origin` refused: a virtual-time run has no live view.
fn refuse_live(args: &RunOptions) -> anyhow::Result<()> {
    if let Some(a) = args.live {
        return Err(config_err(
            format!("--live {a}"),
            "ispace run only (a virtual-time run is over before a viewer connects)",
        ));
    }
    if let Some(o) = args.live_origin.first() {
        return Err(config_err(
            format!("--live-origin {o}"),
            "ispace run only (a virtual-time run has no live view)",
        ));
    }
    Ok(())
}

/// `trajectory.csv` at `path`, its header written, when the run writes it.
fn open_csv(
    args: &RunOptions,
    path: &std::path::Path,
) -> anyhow::Result<Option<std::io::BufWriter<std::fs::File>>> {
    if !args.writes(Output::Csv) {
        return Ok(None);
    }
    let mut c = std::io::BufWriter::new(
        shell::out::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    writeln!(c, "{}", TrajectoryRow::CSV_HEADER)?;
    Ok(Some(c))
}

/// The simulated proxy's counts, keyed as netem-proxy's report keys them: with
/// impairments (`n`), or a law that lost datagrams (`law_loss`).
fn network_part(
    n: &common::scenario::NetworkSettings,
    net_drops: &[NetworkDrops; 2],
    net_counts: &[ImpairCounts; 2],
) -> Option<NetworkPart> {
    let lost = net_drops.iter().any(|d| d.total() > 0);
    (!n.up.is_none() || !n.down.is_none() || lost).then(|| {
        let dir = |i: usize| NetworkDir {
            dropped: net_drops[i].clone(),
            duplicated: net_counts[i].duplicated,
            corrupted: net_counts[i].corrupted,
            fifo_held: net_counts[i].fifo_held,
        };
        NetworkPart {
            up: dir(0),
            down: dir(1),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lab::{resolve, scenario};
    use common::rtt::RateLimit;

    /// A run in the stop-and-wait loop: the tests below pin its behaviour (resends, one
    /// round trip per RTT) and its figures, measured in that loop.
    fn sim(argv: &[&str]) -> SimOutcome {
        let mut all = vec!["--loop", "stop-and-wait"];
        all.extend_from_slice(argv);
        sim_default_loop(&all)
    }

    /// A run in whatever loop `argv` gives (the default's when it names none).
    fn sim_default_loop(argv: &[&str]) -> SimOutcome {
        let argv: Vec<String> = argv.iter().map(|s| s.to_string()).collect();
        let r = resolve(scenario(&argv).unwrap()).unwrap();
        simulate(&r, &common::baseline::weights(&r), |_| {}).unwrap()
    }

    /// The default loop is the periodic one; its figures, regression pins copied from the
    /// runs that made the periodic loop the default (docs/RESULTS.md, "Virtual time"); the
    /// predictors' (`stream`, `gsm+`) since the model's state reconstruction includes the
    /// chassis's load in a turn (`common::gsm::predict::reconstruct`).
    #[test]
    fn the_default_loop_is_periodic_and_keeps_its_figures() {
        let no_flags: Vec<String> = Vec::new();
        assert_eq!(
            scenario(&no_flags).unwrap().plant.loop_mode,
            common::plant_core::LoopMode::Periodic
        );
        let o = sim_default_loop(&[]);
        assert_eq!(o.summary.j, 0.8177936054634076);
        assert_eq!(o.summary.resends, 0, "no resend in the periodic loop");
        let pins = [
            (&["--middleware", "stream"][..], 0.9536492344711556_f64),
            (
                &["--middleware", "gsm+", "--extra-delay", "0.35"][..],
                3.6205054617802475,
            ),
            (&["--middleware", "none"][..], 9.350943930259513),
        ];
        for (argv, j) in pins {
            let o = sim_default_loop(argv);
            assert_eq!(
                o.summary.j.to_bits(),
                j.to_bits(),
                "{argv:?}: J {}",
                o.summary.j
            );
        }
        // The stop-and-wait loop's own pin, the default before the periodic loop.
        assert_eq!(sim(&[]).summary.j, 1.9933365901168285);
    }

    /// The middleware seam (`common::middleware`) leaves every existing middleware's run
    /// bit-identical: J of the builtin path, seed 1, iSpace law and +0.35 s, as measured
    /// before the seam (the default `ispace sim` is the first); regression pins, `gsm+`'s
    /// since the model's state reconstruction includes the chassis's load in a turn.
    #[test]
    fn the_middleware_seam_keeps_every_figure_bit_identical() {
        let pins = [
            ("gsm", "0", 1.9933365901168285),
            ("gsm", "0.35", 3.660718763246621),
            ("gsm+", "0", 1.2531150568568095),
            ("gsm+", "0.35", 2.5919725834891874),
            ("gs", "0", 24.842136155482482),
            ("gs", "0.35", 38.63359174722854),
            ("fp", "0", 5.007235790815122),
            ("fp", "0.35", 19.79754073597234),
            ("none", "0", 25.69544538145446),
            ("none", "0.35", 289.66927867642835),
        ];
        for (mw, extra, j) in pins {
            let o = sim(&["--middleware", mw, "--extra-delay", extra]);
            assert_eq!(
                o.summary.j.to_bits(),
                f64::to_bits(j),
                "{mw} +{extra} s: J {}",
                o.summary.j
            );
        }
        assert_eq!(sim(&[]).summary.j, 1.9933365901168285);
    }

    /// The recorder on a thread of its own (`recording::deferred`, what `ispace sim`
    /// uses) writes the messages the run's thread writes with `SimRecorder`: the same
    /// topics, times and bytes, in the same order; and a loss run (resends, drops) too.
    #[test]
    fn the_recorder_thread_writes_what_the_run_thread_would() {
        use recording::{observe::SimRecorder, read, Recorder, TimeBase};
        let dir = std::env::temp_dir().join(format!("ispace-sim-deferred-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for argv in [
            &["--path", "turn90"][..],
            &["--loss", "0.05", "--seed", "4"][..],
        ] {
            let argv: Vec<String> = argv.iter().map(|s| s.to_string()).collect();
            let r = resolve(scenario(&argv).unwrap()).unwrap();
            let w = common::baseline::weights(&r);
            let id = r.plant_config(&w).plant_id;
            let (a, b) = (dir.join("a.mcap"), dir.join("b.mcap"));
            let mut rec = Recorder::create(&a, TimeBase::VIRTUAL, None).unwrap();
            let mut obs = SimRecorder::new(&mut rec, id, |_: &TrajectoryRow| {});
            let ja = simulate_observed(&r, &w, &mut obs).unwrap().summary.j;
            assert!(obs.error.is_none());
            rec.finish().unwrap();
            let rec = Recorder::create(&b, TimeBase::VIRTUAL, None).unwrap();
            let mut rows = 0;
            let mut obs = Deferred::new(rec, id, |_: &TrajectoryRow| rows += 1).unwrap();
            let jb = simulate_observed(&r, &w, &mut obs).unwrap().summary.j;
            obs.finish().unwrap().finish().unwrap();
            assert_eq!(ja.to_bits(), jb.to_bits(), "{argv:?}");
            let (ma, mb) = (read::read(&a).unwrap(), read::read(&b).unwrap());
            let key =
                |m: &read::Message| (m.topic.clone(), m.log_time, m.publish_time, m.data.clone());
            let ka: Vec<_> = ma.messages.iter().map(key).collect();
            let kb: Vec<_> = mb.messages.iter().map(key).collect();
            assert!(
                ka.len() > 1000 && rows > 0,
                "{argv:?}: {} messages",
                ka.len()
            );
            assert!(
                ka == kb,
                "{argv:?}: {} against {} messages",
                ka.len(),
                kb.len()
            );
            assert_eq!(ma.summary_counts, mb.summary_counts);
        }
        let _ = std::fs::remove_dir_all(&dir);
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

    /// Per-direction impairments act on their direction only, and the rate limit acts:
    /// 1000 B/s adds the serialisation time of a sample and of its reply (about 0.1 s at
    /// 1000 B/s) to every RTT; the run still completes and is bit-identical for a seed.
    #[test]
    fn per_direction_and_rate_flags_reach_the_simulated_network() {
        let impaired = [
            "--gilbert-up",
            "0.05,0.3",
            "--duplicate-down",
            "0.2",
            "--seed",
            "5",
        ];
        let limited = [&impaired[..], &["--rate", "1000", "--rate-queue", "1"]].concat();
        let o = sim(&limited);
        assert!(o.summary.reached_goal, "{:?}", o.summary);
        assert!(o.net_drops[0].0["burst_loss"] > 0, "{:?}", o.net_drops);
        assert!(!o.net_drops[1].0.contains_key("burst_loss"));
        assert!(o.net_counts[1].duplicated > 0 && o.net_counts[0].duplicated == 0);
        // Both flags reach both directions of the simulated network's configuration.
        let sc = scenario(&limited.iter().map(|a| a.to_string()).collect::<Vec<_>>()).unwrap();
        for d in [&sc.network.up, &sc.network.down] {
            assert_eq!(
                d.rate,
                Some(RateLimit {
                    bytes_per_s: 1000.0,
                    queue: 1
                })
            );
        }
        // Stop-and-wait keeps one datagram in flight each way, so the one-place queue is
        // never full here (the proxy's own test, `reliability_bounds`, overflows it); what
        // the limit does to this loop is the serialisation time in every RTT.
        assert!(
            o.net_drops
                .iter()
                .all(|d| !d.0.contains_key("rate_queue_full")),
            "{:?}",
            o.net_drops
        );
        let free = sim(&impaired);
        let grown = o.summary.rtt_mean_s - free.summary.rtt_mean_s;
        assert!(
            grown > 0.09,
            "mean RTT {} with the rate limit, {} without: the serialisation time is missing",
            o.summary.rtt_mean_s,
            free.summary.rtt_mean_s
        );
        let again = sim(&limited);
        assert_eq!(o.summary.j.to_bits(), again.summary.j.to_bits());
        assert_eq!(
            o.summary.rtt_mean_s.to_bits(),
            again.summary.rtt_mean_s.to_bits()
        );
        assert_eq!(o.net_drops, again.net_drops);
        assert_eq!(o.net_counts, again.net_counts);
        let e = scenario(&["--loss-down".into(), "2".into()]).unwrap_err();
        assert!(
            // The validator names both flags that set the value and its scenario key.
            format!("{e:#}").contains(
                "--loss/--loss-down (network.down.loss): 2 must be a probability in [0, 1]"
            ),
            "{e:#}"
        );
    }

    #[test]
    fn the_initial_resend_timeout_is_the_flag() {
        // The first sample's RTT under iSpace delay + 0.35 s is about 0.6 s, and the
        // timeout stays `--resend-initial` until it is answered: the first sample is resent
        // once per timeout that passes before its answer lands (0.1 s: at 0.1 .. 0.5 s;
        // 0.2 s: at 0.2, 0.4 s; 0.3 s: at 0.3 s), the default 1 s not at all. The late
        // answer is still applied. Exact counts: the run is deterministic for the seed
        // (docs/RELIABILITY.md, "Initial resend timeout").
        let mut j = Vec::new();
        for (initial, resends) in [("0.1", 5), ("0.2", 2), ("0.3", 1), ("1", 0)] {
            let o = sim(&["--extra-delay", "0.35", "--resend-initial", initial]);
            assert!(o.summary.reached_goal, "{initial}: {:?}", o.summary);
            assert_eq!(o.summary.resends, resends, "{initial}: {:?}", o.summary);
            j.push(o.summary.j);
        }
        // The resends' samples answered late cost J: the 1 s default is the cheapest.
        assert!(j[0] > j[3] && j[1] > j[3] && j[2] > j[3], "{j:?}");
        let default = sim(&["--extra-delay", "0.35"]);
        assert_eq!(default.summary.resends, 0, "{:?}", default.summary);
        let e = scenario(&["--resend-initial".into(), "0".into()]).unwrap_err();
        assert!(
            format!("{e:#}").contains("--resend-initial (plant.resend_initial): 0"),
            "{e:#}"
        );
    }

    #[test]
    fn a_keyed_run_completes_in_virtual_time() {
        let dir = std::env::temp_dir().join(format!("ispace-sim-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let key = dir.join("k.key");
        std::fs::write(&key, "0123456789abcdef0123456789abcdef\n").unwrap();
        let k = key.display().to_string();
        let keyed = sim(&["--path", "turn90", "--key-file", &k]);
        let plain = sim(&["--path", "turn90"]);
        assert!(keyed.summary.reached_goal, "{:?}", keyed.controller);
        assert_eq!(keyed.controller.drops.total(), 0, "{:?}", keyed.controller);
        // The tag changes no decision; the first contact costs one round trip for the
        // cookie (docs/PROTOCOL.md §20), so the keyed run starts that much later.
        assert_eq!(keyed.controller.cookie_replies, 1, "{:?}", keyed.controller);
        let (jk, jp) = (keyed.summary.j, plain.summary.j);
        assert!((jk / jp - 1.0).abs() < 0.02, "keyed {jk} plain {jp}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn under_loss_every_rtt_is_one_round_trip_of_the_answered_sample() {
        // A constant 0.2 s RTT and 20 % loss: a resend is a fresh sample timed from its own
        // send, so in virtual time every RTT is the 0.2 s exactly, however many resends.
        let o = sim(&[
            "--rtt",
            "const:0.2",
            "--loss",
            "0.2",
            "--path",
            "turn90",
            "--seed",
            "2",
        ]);
        let s = &o.summary;
        assert!(s.reached_goal, "{s:?}");
        assert_eq!(s.resends, 14, "{s:?}");
        assert!((s.rtt_min_s - 0.2).abs() < 1e-9, "{s:?}");
        assert!((s.rtt_max_s - 0.2).abs() < 1e-9, "{s:?}");
    }
}
