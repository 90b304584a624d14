//! The deterministic virtual-time driver of the loop: the same [`PlantCore`] and
//! [`ControllerCore`] the binaries run, connected by a simulated network. One driver,
//! [`run_loop_impaired`], serves every simulated run: each datagram goes through the
//! proxy's own impairment pipeline ([`Impairments`]: loss, bursty loss, rate limit, FIFO,
//! duplication, corruption), whose delay comes from a caller-supplied function (seeded RTT
//! models plug in here). [`run_loop`] is the same driver with no impairment.
//!
//! Events are processed in time order (ties in insertion order), so a run is a pure
//! function of its inputs and seeds.

use crate::controller_core::ControllerCore;
use crate::plant_core::{PlantCore, TrajectoryRow};
use crate::rtt::{DropCounts, Impairments};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

pub use crate::rtt::Dir;

/// Drop reason of a datagram for which the delay function returned `None`.
pub const DROP_DELAY_NONE: &str = "delay_none";

struct Event {
    t: f64,
    order: u64,
    dir: Dir,
    bytes: Vec<u8>,
}

impl PartialEq for Event {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Event {}
impl PartialOrd for Event {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Event {
    // Reversed: BinaryHeap is a max-heap and we want the earliest event first.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .t
            .total_cmp(&self.t)
            .then_with(|| other.order.cmp(&self.order))
    }
}

/// The simulated network: the queue of datagrams in flight, the impairments and the drops.
struct Net<'a, D> {
    queue: BinaryHeap<Event>,
    order: u64,
    impair: &'a mut Impairments,
    delay: D,
    /// `[up, down]`.
    drops: [DropCounts; 2],
}

impl<D: FnMut(Dir) -> Option<f64>> Net<'_, D> {
    /// Send `bytes` at `now` in `dir`: impair it, draw its delay, queue its copies.
    fn send(&mut self, now: f64, dir: Dir, bytes: Vec<u8>) {
        let delay = &mut self.delay;
        let mut lost = false;
        let copies = self.impair.apply(now, dir, bytes, || match delay(dir) {
            Some(d) => d.max(0.0),
            None => {
                lost = true;
                f64::INFINITY
            }
        });
        let counts = &mut self.drops[usize::from(dir == Dir::Down)];
        match copies {
            Err(reason) => counts.add_n(reason, 1),
            Ok(_) if lost => counts.add_n(DROP_DELAY_NONE, 1),
            Ok(copies) => {
                for (at, bytes) in copies {
                    self.order += 1;
                    self.queue.push(Event {
                        t: at.max(now),
                        order: self.order,
                        dir,
                        bytes,
                    });
                }
            }
        }
    }
}

/// Run the loop in virtual time until the plant finishes. `impair` decides loss,
/// duplication, corruption, order and rate per direction, as `netem-proxy` does; `delay(dir)`
/// draws each surviving datagram's one-way delay in seconds, or `None` to lose it. Every
/// ground-truth row is passed to `on_row`. Returns the datagrams the network dropped, by
/// reason, as `[up, down]`.
pub fn run_loop_impaired(
    plant: &mut PlantCore,
    controller: &mut ControllerCore<u32>,
    impair: &mut Impairments,
    delay: impl FnMut(Dir) -> Option<f64>,
    mut on_row: impl FnMut(&TrajectoryRow),
) -> [DropCounts; 2] {
    let mut net = Net {
        queue: BinaryHeap::new(),
        order: 0,
        impair,
        delay,
        drops: [DropCounts::default(), DropCounts::default()],
    };
    while plant.finished().is_none() {
        let Some(tick) = plant.poll_timeout() else {
            break;
        };
        let now;
        match net.queue.peek() {
            Some(ev) if ev.t <= tick => {
                let Some(ev) = net.queue.pop() else { break };
                now = ev.t;
                match ev.dir {
                    Dir::Up => {
                        controller.handle_datagram(now, 0, &ev.bytes);
                        while let Some((_, reply)) = controller.poll_transmit() {
                            net.send(now, Dir::Down, reply);
                        }
                    }
                    Dir::Down => {
                        plant.handle_datagram(now, &ev.bytes);
                    }
                }
            }
            _ => {
                now = tick;
                plant.handle_timeout(now);
            }
        }
        while let Some(pkt) = plant.poll_transmit() {
            net.send(now, Dir::Up, pkt);
        }
        while let Some(row) = plant.poll_row() {
            on_row(&row);
        }
    }
    net.drops
}

/// [`run_loop_impaired`] with no impairment: `delay(dir)` alone delays or loses each
/// datagram.
pub fn run_loop(
    plant: &mut PlantCore,
    controller: &mut ControllerCore<u32>,
    delay: impl FnMut(Dir) -> Option<f64>,
    on_row: impl FnMut(&TrajectoryRow),
) {
    run_loop_impaired(plant, controller, &mut Impairments::none(), delay, on_row);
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
        use crate::rtt::{Impairer, RttModel, RttSpec, SplitPolicy};
        let path = Path::builtin("ispace").unwrap();
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path.clone());
        let mut ctrl = controller(&path, middleware);
        let model = RttModel::new(&RttSpec::BuiltinIspace, None, seed, extra).unwrap();
        let mut imp: Impairer<u64> = Impairer::new(model, SplitPolicy::Uplink);
        run_loop(
            &mut plant,
            &mut ctrl,
            |d| Some(imp.delay_for(&0, d).delay),
            |_| {},
        );
        plant.summary()
    }

    #[test]
    #[ignore = "prints Set A in virtual time"]
    fn print_set_a() {
        for extra in [0.0, 0.35] {
            for mw in ["none", "gsm", "gs", "fp"] {
                let s = run_model(mw, extra, 1);
                eprintln!(
                    "extra {extra} {mw:5}: goal {} J1 {:.4} J2 {:.2} J {:.2} rtt {:.4}",
                    s.reached_goal, s.j1, s.j2, s.j, s.rtt_mean_s
                );
            }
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
        let drops = run_loop_impaired(
            &mut plant,
            &mut ctrl,
            &mut Impairments::none(),
            |d| match d {
                Dir::Up => {
                    n += 1;
                    (!n.is_multiple_of(10)).then_some(0.1)
                }
                Dir::Down => Some(0.0),
            },
            |_| {},
        );
        let s = plant.summary();
        assert!(s.reached_goal, "{s:?}");
        assert!(s.resends > 0);
        assert!(drops[0].0[DROP_DELAY_NONE] > 0 && drops[1].total() == 0);
        // A resend's wait is never taken for an RTT: every RTT is the true 0.1 s + < T.
        assert!(s.rtt_max_s < 0.1 + 1e-9, "max RTT {}", s.rtt_max_s);
        assert!(s.rtt_min_s >= 0.1 - 1e-9);
    }

    fn run_impaired(d: crate::rtt::DirImpairments, seed: u64) -> (PlantSummary, [DropCounts; 2]) {
        let path = Path::builtin("ispace").unwrap();
        let mut ctrl = controller(&path, "gsm");
        let mut plant = PlantCore::new(PlantConfig::default(), UgvParams::ana2(), path);
        let mut imp = Impairments::new(d, d, seed);
        let drops = run_loop_impaired(
            &mut plant,
            &mut ctrl,
            &mut imp,
            |dir| Some(if dir == Dir::Up { 0.24 } else { 0.0 }),
            |_| {},
        );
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
