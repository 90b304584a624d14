//! Deterministic kinematic tests of the trackers: a perfect unicycle (Euler, dt = 0.01 s,
//! command applied directly) driven along local path fixtures and the builtins.

use super::*;
use crate::path::Path;

const DT: f64 = 0.01;

/// What one closed-loop run measured.
#[derive(Debug)]
struct Run {
    reached: bool,
    time: f64,
    max_dist: f64,
    #[allow(dead_code)] // printed in the measurement output
    mean_dist: f64,
    refs_monotone: bool,
}

fn drive(tracker: &mut dyn Tracker, path: &Path, start: Pose, t_max: f64) -> Run {
    let mut pose = start;
    let (mut t, mut max_dist, mut sum_dist, mut n) = (0.0, 0.0f64, 0.0, 0usize);
    let mut last_ref = 0.0;
    let mut refs_monotone = true;
    while t < t_max {
        if path.at_goal(pose.x, pose.y, 0.05) {
            return Run {
                reached: true,
                time: t,
                max_dist,
                mean_dist: sum_dist / n.max(1) as f64,
                refs_monotone,
            };
        }
        let out = tracker.compute(pose, path);
        assert!(
            out.cmd.is_finite() && out.curvature.is_finite(),
            "{out:?} at {pose:?}"
        );
        refs_monotone &= out.reference_d >= last_ref;
        last_ref = out.reference_d;
        pose.x += out.cmd.v * pose.phi.cos() * DT;
        pose.y += out.cmd.v * pose.phi.sin() * DT;
        pose.phi += out.cmd.omega * DT;
        t += DT;
        let d = path.nearest(pose.x, pose.y).distance;
        max_dist = max_dist.max(d);
        sum_dist += d;
        n += 1;
    }
    Run {
        reached: false,
        time: t,
        max_dist,
        mean_dist: sum_dist / n.max(1) as f64,
        refs_monotone,
    }
}

fn qc() -> QuadraticCurve {
    QuadraticCurve::new(QcParams::chapter5())
}

/// Measured with `cargo test -p common --lib tracker::sim_tests -- --nocapture`.
#[test]
fn qc_drives_every_builtin_to_its_goal() {
    // (name, time bound s, max-distance bound m). Measured: ispace 17.17 s / 0.0215 m,
    // turn90 4.89 s / 0.0417 m, halfcircle 10.31 s / 0.00016 m; bounds add a margin.
    let cases = [
        ("ispace", 19.0, 0.03),
        ("turn90", 5.5, 0.05),
        ("halfcircle", 11.0, 0.002),
    ];
    for (name, t_bound, d_bound) in cases {
        let path = Path::builtin(name).unwrap();
        let mut tr = qc();
        let run = drive(&mut tr, &path, path.start_pose(), 120.0);
        println!("QC {name}: {run:?}");
        assert!(run.reached, "{name}: {run:?}");
        assert!(run.time < t_bound, "{name}: {run:?}");
        assert!(run.max_dist < d_bound, "{name}: {run:?}");
        assert!(run.refs_monotone, "{name}");
    }
}

#[test]
fn pp_drives_every_builtin_to_its_goal() {
    for name in crate::path::builtin_names() {
        let path = Path::builtin(name).unwrap();
        let mut tr = PurePursuit::new(PpParams {
            d0: 0.15,
            speed: 0.2,
        });
        let run = drive(&mut tr, &path, path.start_pose(), 120.0);
        println!("PP {name}: {run:?}");
        assert!(run.reached, "{name}: {run:?}");
        assert!(run.max_dist < 0.05, "{name}: {run:?}");
        assert!(run.refs_monotone, "{name}");
    }
}

#[test]
fn vp_drives_every_builtin_to_its_goal() {
    for name in crate::path::builtin_names() {
        let path = Path::builtin(name).unwrap();
        let mut tr = VectorPursuit::new(VpParams {
            d0: 0.15,
            speed: 0.2,
            k: VpParams::DEFAULT_K,
        });
        let run = drive(&mut tr, &path, path.start_pose(), 120.0);
        println!("VP {name}: {run:?}");
        assert!(run.reached, "{name}: {run:?}");
        assert!(run.max_dist < 0.05, "{name}: {run:?}");
        assert!(run.refs_monotone, "{name}");
    }
}

#[test]
fn qc_converges_to_a_straight_path_from_an_offset_start() {
    let path = Path::straight(4.0).unwrap();
    for &(y0, phi0) in &[(0.15, 0.0), (-0.2, 0.3), (0.1, -0.5)] {
        let mut tr = qc();
        let mut pose = Pose::new(0.0, y0, phi0);
        let mut tail_max = 0.0f64;
        for step in 0..1500 {
            let out = tr.compute(pose, &path);
            pose.x += out.cmd.v * pose.phi.cos() * DT;
            pose.y += out.cmd.v * pose.phi.sin() * DT;
            pose.phi += out.cmd.omega * DT;
            if pose.x > 2.0 && pose.x < 3.5 {
                tail_max = tail_max.max(pose.y.abs());
            }
            if path.at_goal(pose.x, pose.y, 0.05) {
                assert!(step > 100);
                break;
            }
        }
        assert!(
            tail_max < 2e-3,
            "offset {y0}: |y| = {tail_max} late in the run"
        );
        assert!(
            path.at_goal(pose.x, pose.y, 0.05),
            "offset {y0}: ended at {pose:?}"
        );
    }
}

#[test]
fn a_sign_matches_the_side_of_the_path() {
    let path = Path::straight(3.0).unwrap();
    for &y in &[0.05, 0.1, 0.2] {
        let mut left = qc();
        let out = left.compute(Pose::new(0.0, y, 0.0), &path);
        assert!(
            left.last_a() < 0.0 && out.cmd.omega < 0.0,
            "left of the path must turn right"
        );
        let mut right = qc();
        let out = right.compute(Pose::new(0.0, -y, 0.0), &path);
        assert!(
            right.last_a() > 0.0 && out.cmd.omega > 0.0,
            "right of the path must turn left"
        );
        // Facing backwards (e_x < 0): K < 0, the robot reverses.
        let mut back = qc();
        let out = back.compute(Pose::new(0.05, y, std::f64::consts::PI), &path);
        assert!(out.cmd.v < 0.0 && out.curvature.is_finite());
    }
}

#[test]
fn qc_look_ahead_and_reference_geometry() {
    let path = Path::straight(3.0).unwrap();
    let mut tr = qc();
    let pose = Pose::new(0.05, 0.1, 0.0);
    let out = tr.compute(pose, &path);
    // First step: A_prev = 0, d0 = d_max; the reference is on the path at distance d_max.
    let d = (out.reference[0] - pose.x).hypot(out.reference[1] - pose.y);
    assert!((d - 0.2473).abs() < 1e-12);
    assert!(out.reference[1].abs() < 1e-12 && out.reference[0] > pose.x);
    let (ex, ey) = robot_frame_error(pose, out.reference);
    let a = ey / (ex * ex);
    assert!((tr.last_a() - a).abs() < 1e-12);
    assert!((out.cmd.v - 0.45 / (1.0 + a.abs())).abs() < 1e-12);
    assert!((out.cmd.omega - 2.0 * a * out.cmd.v).abs() < 1e-12);
    assert!((out.curvature - 2.0 * a).abs() < 1e-12);
    // Next step uses d0 = d_max / (1 + beta |A|), not below d_min.
    let p = QcParams::chapter5();
    let d0 = p.look_ahead(a);
    let out2 = tr.compute(pose, &path);
    assert!(out2.reference_d >= out.reference_d);
    assert!((p.look_ahead(1e6) - p.d_min).abs() < 1e-15);
    assert!(d0 < 0.2473 && d0 >= p.d_min);
}

#[test]
fn reference_never_moves_backwards_and_is_held_when_behind() {
    let path = Path::straight(3.0).unwrap();
    let mut tr = qc();
    let a = tr.compute(Pose::new(1.0, 0.0, 0.0), &path);
    // Robot 1 m from the previous reference (P(0)): no point at d0 forward, so held at 0.
    assert_eq!(a.reference_d, 0.0);
    assert!(tr.navigator().held());
    let b = tr.compute(Pose::new(0.05, 0.0, 0.0), &path);
    assert!(b.reference_d > 0.2);
    // The robot jumps back to the start: the reference does not follow it.
    let c = tr.compute(Pose::new(0.0, 0.0, 0.0), &path);
    assert_eq!(c.reference_d, b.reference_d);
    assert!(c.cmd.is_finite());
    // Reset forgets it.
    tr.reset();
    let d = tr.compute(Pose::new(0.0, 0.0, 0.0), &path);
    assert!((d.reference_d - 0.2473).abs() < 1e-12);
    assert_eq!(tr.last_a(), 0.0);
}

#[test]
fn end_point_is_the_reference_near_the_end() {
    let path = Path::straight(1.0).unwrap();
    let mut tr = qc();
    tr.compute(Pose::new(0.0, 0.0, 0.0), &path);
    for i in 1..=8 {
        tr.compute(Pose::new(0.1 * i as f64, 0.0, 0.0), &path);
    }
    let out = tr.compute(Pose::new(0.9, 0.01, 0.0), &path);
    assert_eq!(out.reference_d, 1.0);
    assert_eq!(out.reference, [1.0, 0.0]);
}

#[test]
fn no_nan_on_or_beside_the_reference_point() {
    // A path shorter than d0: from its end, the reference is the end point = the robot.
    let path = Path::straight(0.05).unwrap();
    let mut tr = qc();
    let out = tr.compute(Pose::new(0.05, 0.0, 0.7), &path);
    assert_eq!(out.reference_d, 0.05);
    assert!(out.cmd.is_finite() && out.curvature.is_finite());
    assert_eq!(out.curvature, 0.0);
    assert_eq!(out.cmd.v, 0.45);
    // Reference exactly beside the robot (e_x = 0): clamped A, turn on the spot.
    assert_eq!(parabola_a(0.0, 0.1), A_MAX);
    assert_eq!(parabola_a(0.0, -0.1), -A_MAX);
    assert_eq!(parabola_a(-1e-300, 0.1), -A_MAX);
    assert_eq!(parabola_a(0.0, 0.0), 0.0);
    let mut tr = qc();
    let out = tr.compute(Pose::new(0.0, -0.05, std::f64::consts::FRAC_PI_2), &path);
    assert!(out.cmd.is_finite() && out.curvature.is_finite());
    // Non-finite pose: stop, state untouched.
    let out = tr.compute(Pose::new(f64::NAN, 0.0, 0.0), &path);
    assert_eq!(out.cmd, Command::STOP);
    let mut pp = PurePursuit::new(PpParams {
        d0: 0.2,
        speed: 0.2,
    });
    assert_eq!(
        pp.compute(Pose::new(0.0, f64::INFINITY, 0.0), &path).cmd,
        Command::STOP
    );
    let out = pp.compute(Pose::new(0.05, 0.0, 0.0), &path);
    assert!(out.cmd.is_finite());
}

#[test]
fn pp_curvature_and_speed() {
    let path = Path::straight(3.0).unwrap();
    let mut pp = PurePursuit::new(PpParams {
        d0: 0.25,
        speed: 0.3,
    });
    let pose = Pose::new(0.2, 0.1, 0.0);
    let out = pp.compute(pose, &path);
    let (_, ey) = robot_frame_error(pose, out.reference);
    assert!((out.curvature - 2.0 * ey / 0.0625).abs() < 1e-12);
    assert_eq!(out.cmd.v, 0.3);
    assert!((out.cmd.omega - 0.3 * out.curvature).abs() < 1e-12);
    assert!(out.curvature < 0.0);
    assert_eq!(pp.name(), "pp");
    pp.reset();
    let again = pp.compute(pose, &path);
    assert_eq!(again, out);
}

#[test]
fn qc_chapter4_speed_and_a_dense_polyline() {
    // Chapter IV gain on its own test path.
    let path = Path::builtin("turn90").unwrap();
    let mut tr = QuadraticCurve::new(QcParams::chapter4());
    let run = drive(&mut tr, &path, path.start_pose(), 60.0);
    println!("QC chapter4 turn90: {run:?}");
    assert!(
        run.reached && run.time < 15.5 && run.max_dist < 0.05,
        "{run:?}"
    );
    // A 2000-vertex polyline approximating a 1 m radius left half circle.
    let pts: Vec<[f64; 2]> = (0..=2000)
        .map(|i| {
            let a = std::f64::consts::PI * i as f64 / 2000.0;
            [a.cos() - 1.0, a.sin()]
        })
        .collect();
    let poly = Path::from_polyline("poly", &pts).unwrap();
    let mut tr = qc();
    let run = drive(&mut tr, &poly, poly.start_pose(), 60.0);
    println!("QC polyline half circle: {run:?}");
    assert!(
        run.reached && run.time < 11.0 && run.max_dist < 0.002,
        "{run:?}"
    );
}
