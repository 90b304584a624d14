//! The deterministic virtual-time driver of the loop: the same [`PlantCore`] and
//! [`ControllerCore`] the binaries run, connected by the same network core netem-proxy
//! runs ([`ProxyCore`], keyed by plant id): its flow table, its impairments (loss, bursty
//! loss, rate limit, FIFO, duplication, corruption), its delays (the seeded RTT model with
//! per-flow pairing, or any [`DelaySource`]) and its release queue, which is the one event
//! queue of the run. [`run_loop_net`] drives a core the caller built (as `ispace sim`
//! does, with the proxy's RTT pairing and impairments); [`run_loop`] builds one with no
//! impairment around a per-direction delay function.
//!
//! Each datagram is handed to the core at its virtual arrival instant; the earliest of the
//! next release and the plant's next tick is processed first (a release first on a tie,
//! releases in time order, ties in arrival order), so a run is a pure function of its
//! inputs and seeds. The controller sees each flow as one peer (the flow id), as it sees
//! each upstream socket of the proxy.

use crate::controller_core::{ControllerConfig, ControllerCore, Decision};
use crate::plant_core::{PlantConfig, PlantCore, TrajectoryRow};
use crate::proxy_core::{DelayFn, DelayRecord, DelaySource, Origin, ProxyCore, ProxyCoreConfig};
use crate::rtt::{DropReason, Impairments, NetworkDrops, RttPairing};
use crate::scenario::{Resolved, ScenarioError};

pub use crate::rtt::Dir;

/// Drop reason of a datagram for which the delay function returned `None`.
pub const DROP_DELAY_NONE: &str = DropReason::DelayNone.as_str();

/// What a virtual-time run shows as it goes, for a caller that records it (every method
/// optional): each ground-truth row (with the plant, for its costs so far), each datagram
/// handed to the network (`sent`) and delivered by it (`delivered`, at its arrival), each
/// command the plant applied, each decision of the controller, and each delay the network
/// applied (when its core records them, [`ProxyCoreConfig::record`]).
pub trait LoopObserver {
    fn row(&mut self, _plant: &PlantCore, _row: &TrajectoryRow) {}
    fn sent(&mut self, _now: f64, _dir: Dir, _bytes: &[u8]) {}
    fn delivered(&mut self, _now: f64, _dir: Dir, _bytes: &[u8]) {}
    fn applied(&mut self, _now: f64, _plant: &PlantCore, _bytes: &[u8]) {}
    fn decision(&mut self, _now: f64, _decision: &Decision) {}
    fn delay(&mut self, _record: &DelayRecord) {}
}

/// An observer of the rows alone.
pub struct Rows<F>(pub F);

impl<F: FnMut(&TrajectoryRow)> LoopObserver for Rows<F> {
    fn row(&mut self, _plant: &PlantCore, row: &TrajectoryRow) {
        (self.0)(row)
    }
}

/// Run the loop in virtual time until the plant finishes, through `net` (its client key is
/// the plant id). Every ground-truth row is passed to `on_row`. Returns the datagrams the
/// network dropped, by reason, as `[up, down]`; the rest of `net`'s counters stay there.
pub fn run_loop_net<D: DelaySource>(
    plant: &mut PlantCore,
    controller: &mut ControllerCore<u32>,
    net: &mut ProxyCore<u32, D>,
    on_row: impl FnMut(&TrajectoryRow),
) -> [NetworkDrops; 2] {
    run_loop_observed(plant, controller, net, &mut Rows(on_row))
}

/// [`run_loop_net`], showing the run to `obs` as it goes. Observing changes nothing of
/// the run.
pub fn run_loop_observed<D: DelaySource, O: LoopObserver>(
    plant: &mut PlantCore,
    controller: &mut ControllerCore<u32>,
    net: &mut ProxyCore<u32, D>,
    obs: &mut O,
) -> [NetworkDrops; 2] {
    while step_observed(plant, controller, net, obs).is_some() {}
    [net.drops(Dir::Up).clone(), net.drops(Dir::Down).clone()]
}

/// One event of [`run_loop_observed`]: the earliest of the next release and the plant's
/// next tick, handled and drained (a release first on a tie). Returns its instant, or
/// `None` when the plant has finished (nothing is then done). A caller that steps the loop
/// itself (the Python package's Gymnasium environment) calls this until the time it wants.
pub fn step_observed<D: DelaySource, O: LoopObserver>(
    plant: &mut PlantCore,
    controller: &mut ControllerCore<u32>,
    net: &mut ProxyCore<u32, D>,
    obs: &mut O,
) -> Option<f64> {
    if plant.finished().is_some() {
        return None;
    }
    let client = plant.config().plant_id;
    let tick = plant.poll_timeout()?;
    let now;
    match net.poll_timeout() {
        Some(at) if at <= tick => {
            now = at;
            let tx = net.poll_transmit(now)?;
            net.handle_sent(tx.dir, tx.at, now, true);
            obs.delivered(now, tx.dir, &tx.payload);
            match tx.dir {
                Dir::Up => {
                    let peer = u32::try_from(tx.flow).expect("fewer than 2^32 flows");
                    controller.handle_datagram(now, peer, &tx.payload);
                    if let Some(d) = controller.poll_decision() {
                        obs.decision(now, &d);
                    }
                    while let Some((peer, reply)) = controller.poll_transmit() {
                        obs.sent(now, Dir::Down, &reply);
                        net.handle_datagram(now, Origin::Upstream(u64::from(peer)), &reply);
                    }
                }
                Dir::Down => {
                    if plant.handle_datagram(now, &tx.payload) {
                        obs.applied(now, plant, &tx.payload);
                    }
                }
            }
        }
        _ => {
            now = tick;
            plant.handle_timeout(now);
        }
    }
    while let Some(pkt) = plant.poll_transmit() {
        obs.sent(now, Dir::Up, &pkt);
        net.handle_datagram(now, Origin::Client(client), &pkt);
    }
    // No sockets to open or close in virtual time.
    while net.poll_event().is_some() {}
    while let Some(r) = net.poll_record() {
        obs.delay(&r);
    }
    while let Some(row) = plant.poll_row() {
        obs.row(plant, &row);
    }
    Some(now)
}

/// A network core with netem-proxy's default bounds, `impair`, and delays from
/// `delay(dir)`: a delay in seconds, or `None` to lose the datagram.
pub fn net_with<F: FnMut(Dir) -> Option<f64>>(
    impair: Impairments,
    delay: F,
) -> ProxyCore<u32, DelayFn<F>> {
    ProxyCore::new(ProxyCoreConfig::default(), impair, DelayFn(delay))
}

/// The three cores of a virtual run of a scenario, as `ispace sim` and the Python package
/// build them.
pub struct VirtualCores {
    pub plant: PlantCore,
    pub controller: ControllerCore<u32>,
    pub net: ProxyCore<u32>,
}

/// The cores of a virtual run of `r`: the plant of `plant_cfg` on the scenario's robot and
/// path; the controller of `controller_cfg`, holding the scenario's key as the binaries do
/// (`controller --key-file`); and the network of the scenario's RTT law (its per-flow
/// pairing), impairments and queue, recording the delays it applies (which changes no
/// decision of the core). Fails when the RTT law cannot be built.
pub fn virtual_cores(
    r: &Resolved,
    plant_cfg: PlantConfig,
    controller_cfg: ControllerConfig,
) -> Result<VirtualCores, ScenarioError> {
    let net = r.network_config();
    let model = net.rtt_model()?;
    let plant = PlantCore::new(plant_cfg, r.robot.clone(), (*r.path).clone());
    let mut controller: ControllerCore<u32> = ControllerCore::new(controller_cfg);
    if let Some(k) = r.key.clone() {
        controller.set_key(k);
    }
    let core = ProxyCoreConfig {
        queue: net.queue,
        record: true,
        ..ProxyCoreConfig::default()
    };
    let pairing = RttPairing::new(model, net.split);
    Ok(VirtualCores {
        plant,
        controller,
        net: ProxyCore::new(core, net.impairments(), pairing),
    })
}

/// [`run_loop_net`] with no impairment: `delay(dir)` alone delays or loses each datagram.
pub fn run_loop(
    plant: &mut PlantCore,
    controller: &mut ControllerCore<u32>,
    delay: impl FnMut(Dir) -> Option<f64>,
    on_row: impl FnMut(&TrajectoryRow),
) {
    let mut net = net_with(Impairments::none(), delay);
    run_loop_net(plant, controller, &mut net, on_row);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::controller;
    use crate::path::Path;
    use crate::plant_core::{PlantConfig, PlantSummary};
    use crate::ugv::UgvParams;

    fn run(path: &str, middleware: &str, rtt: f64) -> PlantSummary {
        let path = Path::builtin(path).unwrap();
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path.clone());
        let mut ctrl = controller(&path, middleware);
        run_loop(
            &mut plant,
            &mut ctrl,
            |d| Some(if d == Dir::Up { rtt } else { 0.0 }),
            |_| {},
        );
        plant.summary()
    }

    #[test]
    fn no_delay_loop_reaches_the_goal_with_j_about_one() {
        let s = run("ispace", "none", 0.0);
        assert!(s.reached_goal, "{s:?}");
        // DEFAULT_WEIGHTS are normalised on exactly this run.
        let w = crate::cost::CostWeights::normalised_to(s.j1, s.j2);
        let d = crate::plant_core::DEFAULT_WEIGHTS;
        assert!((w.w1 / d.w1 - 1.0).abs() < 1e-3, "w1 {} vs {}", w.w1, d.w1);
        assert!((w.w2 / d.w2 - 1.0).abs() < 1e-3, "w2 {} vs {}", w.w2, d.w2);
        assert!(
            (s.j - 1.0).abs() < 0.05,
            "J = {} (weights are normalised on this run)",
            s.j
        );
    }

    #[test]
    fn gsm_beats_no_middleware_under_constant_delay() {
        let none = run("ispace", "none", 0.24);
        let gsm = run("ispace", "gsm", 0.24);
        assert!(gsm.reached_goal && none.reached_goal);
        assert!(gsm.j < none.j, "gsm {} none {}", gsm.j, none.j);
        assert!(gsm.rtt_mean_s > 0.239 && gsm.rtt_mean_s < 0.251);
    }

    fn run_model(middleware: &str, extra: f64, seed: u64) -> PlantSummary {
        use crate::rtt::{RttModel, RttPairing, RttSpec, SplitPolicy};
        let path = Path::builtin("ispace").unwrap();
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path.clone());
        let mut ctrl = controller(&path, middleware);
        let model = RttModel::new(&RttSpec::BuiltinIspace, None, seed, extra).unwrap();
        let pairing = RttPairing::new(model, SplitPolicy::Uplink);
        let mut net = ProxyCore::new(ProxyCoreConfig::default(), Impairments::none(), pairing);
        run_loop_net(&mut plant, &mut ctrl, &mut net, |_| {});
        plant.summary()
    }

    #[test]
    fn the_cores_rtt_pairing_draws_as_a_delay_function_of_the_same_model() {
        use crate::rtt::{RttModel, RttPairing, RttSpec, SplitPolicy};
        let through_core = run_model("gsm", 0.35, 4);
        let path = Path::builtin("ispace").unwrap();
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path.clone());
        let mut ctrl = controller(&path, "gsm");
        let model = RttModel::new(&RttSpec::BuiltinIspace, None, 4, 0.35).unwrap();
        let mut p: RttPairing<u32> = RttPairing::new(model, SplitPolicy::Uplink);
        run_loop(
            &mut plant,
            &mut ctrl,
            |d| p.delay_for(&0, d, 0.0).map(|a| a.delay),
            |_| {},
        );
        let plain = plant.summary();
        assert_eq!(
            (through_core.j.to_bits(), through_core.samples),
            (plain.j.to_bits(), plain.samples)
        );
    }

    #[test]
    fn set_a_in_virtual_time_keeps_its_figures() {
        // Seed 1, the builtin iSpace law (+ 0.35 s). The unprotected runs are the rows of
        // docs/RESULTS.md's virtual-time table; `fixtures::controller`'s GSM predicts with
        // the reference command, the literal FP that RESULTS.md's "FP source" scores.
        let expect = [
            (0.0, "none", 25.70),
            (0.0, "gsm", 4.33),
            (0.0, "gs", 24.84),
            (0.0, "fp", 5.37),
            (0.35, "none", 289.67),
            (0.35, "gsm", 3.82),
            (0.35, "gs", 38.63),
            (0.35, "fp", 21.21),
        ];
        for (extra, mw, j) in expect {
            let s = run_model(mw, extra, 1);
            assert!(s.reached_goal, "+{extra} s {mw}: {s:?}");
            assert!(
                (s.j - j).abs() <= 0.005,
                "+{extra} s {mw}: J {} not {j}",
                s.j
            );
        }
    }

    #[test]
    fn runs_are_bit_identical() {
        let a = run("turn90", "gsm", 0.2);
        let b = run("turn90", "gsm", 0.2);
        assert_eq!(a.j.to_bits(), b.j.to_bits());
        assert_eq!(a.samples, b.samples);
    }

    #[test]
    fn lost_datagrams_are_resent_and_the_run_completes() {
        let path = Path::builtin("turn90").unwrap();
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path.clone());
        let mut ctrl = controller(&path, "gsm");
        let mut n = 0u64;
        // Lose every 10th uplink datagram.
        let mut net = net_with(Impairments::none(), |d| match d {
            Dir::Up => {
                n += 1;
                (!n.is_multiple_of(10)).then_some(0.1)
            }
            Dir::Down => Some(0.0),
        });
        let drops = run_loop_net(&mut plant, &mut ctrl, &mut net, |_| {});
        let s = plant.summary();
        assert!(s.reached_goal, "{s:?}");
        assert!(s.resends > 0);
        assert!(drops[0].0[DROP_DELAY_NONE] > 0 && drops[1].total() == 0);
        // A resend's wait is never taken for an RTT: every RTT is the true 0.1 s + < T.
        assert!(s.rtt_max_s < 0.1 + 1e-9, "max RTT {}", s.rtt_max_s);
        assert!(s.rtt_min_s >= 0.1 - 1e-9);
    }

    fn run_impaired(d: crate::rtt::DirImpairments, seed: u64) -> (PlantSummary, [NetworkDrops; 2]) {
        let path = Path::builtin("ispace").unwrap();
        let mut ctrl = controller(&path, "gsm");
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path);
        let mut net = net_with(Impairments::new(d, d, seed), |dir| {
            Some(if dir == Dir::Up { 0.24 } else { 0.0 })
        });
        let drops = run_loop_net(&mut plant, &mut ctrl, &mut net, |_| {});
        (plant.summary(), drops)
    }

    #[test]
    fn loss_duplication_and_corruption_in_virtual_time() {
        let lossy = crate::rtt::DirImpairments {
            loss: 0.05,
            gilbert: Some(crate::rtt::Gilbert::parse("0.02,0.3").unwrap()),
            duplicate: 0.05,
            corrupt: 0.02,
            reorder: false,
            ..Default::default()
        };
        let (s, drops) = run_impaired(lossy, 9);
        assert!(s.reached_goal, "{s:?}");
        let lost = drops[0].total() + drops[1].total();
        assert!(lost > 5 && s.resends >= lost / 2, "{drops:?} {s:?}");
        assert!(drops[0].0.contains_key("loss") && drops[0].0.contains_key("burst_loss"));
        // Corrupted copies are rejected by the decoder; duplicates as stale.
        assert!(s.dropped_malformed + s.dropped_stale > 0, "{s:?}");
        // Deterministic for a seed.
        let (again, d2) = run_impaired(lossy, 9);
        assert_eq!(
            (again.j.to_bits(), again.samples),
            (s.j.to_bits(), s.samples)
        );
        assert_eq!(d2, drops);
    }

    #[test]
    fn no_impairment_is_the_plain_loop() {
        let plain = run("ispace", "gsm", 0.24);
        let (s, drops) = run_impaired(crate::rtt::DirImpairments::default(), 1);
        assert_eq!(
            (plain.j.to_bits(), plain.samples),
            (s.j.to_bits(), s.samples)
        );
        assert_eq!(drops[0].total() + drops[1].total(), 0);
    }

    #[test]
    fn the_plant_summarises_every_rtt_it_measured() {
        let path = Path::builtin("turn90").unwrap();
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path.clone());
        let mut ctrl = controller(&path, "gsm");
        let mut n = 0u32;
        // RTTs of 0.1 s + a varying part, so the quantiles are not trivial.
        run_loop(
            &mut plant,
            &mut ctrl,
            |d| {
                n += 1;
                Some(if d == Dir::Up {
                    0.1 + f64::from(n % 7) * 0.003
                } else {
                    0.0
                })
            },
            |_| {},
        );
        let s = plant.summary();
        assert_eq!(plant.counters().rtt.count(), s.rtt_count);
        assert_eq!(s.rtt_count, s.commands_applied);
        assert!(
            s.rtt_min_s > 0.1 - 1e-9 && s.rtt_max_s < 0.1 + 6.0 * 0.003 + 1e-9,
            "{s:?}"
        );
        assert!(s.rtt_p99_s > s.rtt_p50_s);
    }
}
