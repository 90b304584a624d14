//! Tests of `stream`: its plan is the controller's own tracker in closed loop on the
//! robot's model, its in-flight part follows the plan the robot holds under the plant's
//! law, and in closed loop with a plant tracking plans it reaches the goal and predicts
//! the landing pose to millimetres.

use super::*;
use crate::controller_core::{ControllerCore, TrackerKind};
use crate::fixtures::controller;
use crate::gsm::predict::reconstruct;
use crate::plant_core::{PlantConfig, PlantCore};
use crate::sim::{run_loop, Dir};
use crate::tracker::kanayama::PlanTracker;
use crate::tracker::QcParams;
use proto::wire::ReferencePoint;

const T: f64 = 0.01;

fn setup() -> (Arc<Path>, Box<dyn Middleware>, Box<dyn Tracker>) {
    let path = Arc::new(Path::builtin("ispace").unwrap());
    let gsm = GsmConfig::preset("none").unwrap();
    let mw = MiddlewareSpec::new(MiddlewareKind::STREAM).build(&gsm, &path);
    (path, mw, TrackerKind::Qc(QcParams::chapter5()).build())
}

fn at_rest(path: &Path, seq: u64, t: f64, applied_seq: u64) -> Sample {
    Sample {
        seq,
        t,
        applied_seq,
        pose: path.start_pose(),
        applied: Command::STOP,
        measured: Command::STOP,
    }
}

/// One sample through the middleware and the tracker, as the controller core calls them.
fn plan_for(
    mw: &mut dyn Middleware,
    tracker: &mut dyn Tracker,
    path: &Path,
    s: &Sample,
) -> (Pose, TrackerOutput, Plan) {
    mw.handle_sample(0.0, s);
    // The tracker sees the sample's pose, then runs on the prediction.
    assert_eq!(mw.poll_walk(), &[s.pose]);
    for p in mw.poll_walk() {
        tracker.compute(*p, path);
    }
    let pose = mw.poll_pose();
    let out = tracker.compute(pose, path);
    mw.handle_tracker(&out);
    assert_eq!(mw.poll_command(), out.cmd);
    let plan = mw.poll_reference(tracker, path).expect("a plan");
    (pose, out, plan)
}

#[test]
fn the_plan_is_the_trackers_closed_loop_on_the_model() {
    let (path, mut mw, mut tracker) = setup();
    // RTTs of 50 ms: horizon 2 x 50 + 200 ms = 0.3 s, a point every period, landing at 5.
    mw.handle_rtt(0.05);
    let s = at_rest(&path, 1, 0.0, 0);
    let mut copy = tracker.box_clone();
    let (pose, out, plan) = plan_for(&mut *mw, &mut *tracker, &path, &s);
    assert_eq!(
        (plan.start_ns, plan.spacing_ns, plan.len()),
        (0, 10_000_000, 31)
    );
    // The same model from the same state: holding the reported command to the landing...
    let mut ugv = reconstruct(&UgvParams::ana2(), s.pose, s.measured);
    for k in 0..5 {
        assert_eq!(
            plan.points()[k],
            ReferencePoint::new(ugv.pose(), Command::STOP)
        );
        ugv.set_command(Command::STOP);
        ugv.step(T);
    }
    assert_eq!(pose, ugv.pose());
    // ...then the controller's tracker (a copy of its state), having seen the sample's
    // pose, on the model every period.
    copy.compute(s.pose, &path);
    assert_eq!(copy.compute(pose, &path), out);
    let mut cmd = out.cmd;
    for k in 5..31 {
        assert_eq!(
            plan.points()[k],
            ReferencePoint::new(ugv.pose(), cmd),
            "point {k}"
        );
        ugv.set_command(cmd);
        ugv.step(T);
        cmd = copy.compute(ugv.pose(), &path).cmd;
    }
    assert!(plan.points()[30].v > 0.1, "the robot is under way");
    // A longer delay: the horizon grows, the spacing coarsens, the points stay within the
    // packet.
    mw.handle_rtt(0.9);
    let (_, _, long) = plan_for(&mut *mw, &mut *tracker, &path, &at_rest(&path, 2, 0.0, 0));
    assert_eq!(long.spacing_ns, 40_000_000);
    assert!(long.len() <= proto::wire::MAX_REFERENCE_POINTS && long.end_s() >= 2.0);
}

#[test]
fn in_flight_the_robot_follows_the_plan_it_holds() {
    let (path, mut mw, mut tracker) = setup();
    mw.handle_rtt(0.05);
    let (_, _, first) = plan_for(&mut *mw, &mut *tracker, &path, &at_rest(&path, 1, 0.0, 0));
    let held = PlanTracker {
        anchor: 0.0,
        plan: first,
    };
    // The next sample, 60 ms on, reports the robot on the first plan.
    let (pose, ff) = first.at(0.06).unwrap();
    let s = Sample {
        seq: 2,
        t: 0.06,
        applied_seq: 1,
        pose,
        applied: ff,
        measured: ff,
    };
    let (_, _, second) = plan_for(&mut *mw, &mut *tracker, &path, &s);
    let mut ugv = reconstruct(&UgvParams::ana2(), s.pose, s.measured);
    for k in 0..5 {
        let cmd = held.command(0.06 + k as f64 * T, ugv.pose()).unwrap();
        assert_eq!(
            second.points()[k],
            ReferencePoint::new(ugv.pose(), cmd),
            "{k}"
        );
        ugv.set_command(cmd);
        ugv.step(T);
    }
    // A sample whose command answered no plan kept: the robot holds its reported command.
    let s = Sample {
        applied_seq: 99,
        ..s
    };
    let (_, _, third) = plan_for(&mut *mw, &mut *tracker, &path, &s);
    assert_eq!(
        third.points()[1].cmd(),
        Command::new(ff.v as f32 as f64, ff.omega as f32 as f64)
    );
}

#[test]
fn in_closed_loop_it_reaches_the_goal_and_predicts_the_landing() {
    let path = Path::builtin("ispace").unwrap();
    let cfg = PlantConfig {
        mode: crate::plant_core::PlantMode::TrackPlans,
        ..PlantConfig::default()
    };
    let mut plant = PlantCore::new(cfg, UgvParams::ana2(), path.clone());
    let mut ctrl: ControllerCore<u32> = controller(&path, "stream");
    run_loop(
        &mut plant,
        &mut ctrl,
        |d| Some(if d == Dir::Up { 0.3 } else { 0.0 }),
        |_| {},
    );
    let s = plant.summary();
    assert!(
        s.reached_goal && s.plan_ends == 0 && s.watchdog_stops == 0,
        "{s:?}"
    );
    // Streamed, a 0.3 s delay costs next to nothing (gsm+ pays about a quarter of J at
    // the iSpace law's 0.24 s, docs/ARENA.md).
    assert!(s.j < 1.05, "J {}", s.j);
    let c = ctrl.counters();
    // Every reply is a plan, but a last `FLAG_DONE` one if the controller saw the goal.
    assert!(c.plans > 10 && c.plans + 1 >= c.replies, "{c:?}");
    let e = ctrl.prediction_errors().summary();
    assert!(e.count > 10 && e.p50 < 3e-3, "{e:?}");
}
