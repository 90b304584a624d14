//! Model-level tests of the UGV: calibration, invariants, integrator accuracy, sweeps.

use super::params::{ANA2_KI, ANA2_KP};
use super::response::{mechanical_time_constant, step_response};
use super::*;

fn robot(p: UgvParams, phi0: f64, cmd: Command) -> Ugv {
    let mut u = Ugv::new(p, Pose::new(0.0, 0.0, phi0));
    u.set_command(cmd);
    u
}

fn max_state_diff(a: &UgvState, b: &UgvState) -> f64 {
    let (x, y) = (dynamics::state_vec(a), dynamics::state_vec(b));
    (x - y).amax()
}

/// PI output voltages (unsaturated) of the two wheels.
fn pi_voltages(u: &Ugv) -> [f64; 2] {
    let p = &u.params;
    let c = u.command();
    let wr = (c.v + p.b1 * c.omega) / p.r;
    let wl = (c.v - p.b1 * c.omega) / p.r;
    [
        p.kp * (wr - u.state.w_r) + p.ki * u.state.z_r,
        p.kp * (wl - u.state.w_l) + p.ki * u.state.z_l,
    ]
}

#[test]
fn calibrated_step_response_of_ana2() {
    let p = UgvParams::ana2();
    let t63 = response_time(&p, 0.632);
    assert!((t63 / T63_TARGET - 1.0).abs() < 0.01, "t63 = {t63}");
    assert!(
        (t63 - T63_TARGET).abs() < 1e-5,
        "hard-coded gains drifted: t63 = {t63}"
    );
    // first-order shape: close to 1 - exp(-t/tau) everywhere, no overshoot
    let r = step_response(&p, 0.1, 1e-3, 3.0);
    let worst = r
        .iter()
        .map(|&(t, y)| (y - (1.0 - (-t / T63_TARGET).exp())).abs())
        .fold(0.0, f64::max);
    assert!(worst < 2e-3, "deviation from first order {worst}");
    let peak = r.iter().map(|x| x.1).fold(0.0, f64::max);
    assert!(peak <= 1.0 + 1e-9, "overshoot {peak}");
    // T_UGV (50 %) of a first-order system: tau ln 2
    let t50 = response_time(&p, 0.5);
    assert!(
        (t50 / (T63_TARGET * 2f64.ln()) - 1.0).abs() < 0.01,
        "t50 = {t50}"
    );
}

#[test]
fn calibration_reproduces_the_hard_coded_gains() {
    let (kp, ki) = calibrate_pi(&UgvParams::ana2(), T63_TARGET);
    assert!((kp / ANA2_KP - 1.0).abs() < 1e-6, "kp {kp}");
    assert!((ki / ANA2_KI - 1.0).abs() < 1e-6, "ki {ki}");
    assert!((ki / kp * mechanical_time_constant(&UgvParams::ana2()) - 1.0).abs() < 1e-12);
    // a different target gives a different, still accurate, calibration
    let mut p = UgvParams::ana2();
    (p.kp, p.ki) = calibrate_pi(&p, 0.5);
    assert!((response_time(&p, 0.632) - 0.5).abs() < 1e-5);
}

#[test]
fn saturation_leaves_steps_up_to_1_m_per_s_untouched() {
    let p = UgvParams::ana2();
    let mut unlimited = p.clone();
    unlimited.v_supply = 1e9;
    for v in [0.1, 0.3, 1.0] {
        let a = step_response_time(&p, 0.632, v);
        let b = step_response_time(&unlimited, 0.632, v);
        assert_eq!(a, b, "v_step {v}");
    }
    // 1 m/s is reachable and never saturates on the way
    let mut u = robot(p.clone(), 0.0, Command::new(1.0, 0.0));
    let mut peak: f64 = 0.0;
    for _ in 0..3000 {
        u.step(1e-3);
        peak = peak.max(pi_voltages(&u)[0].abs());
    }
    assert!(
        (u.body_velocity().v - 1.0).abs() < 1e-3,
        "{:?}",
        u.body_velocity()
    );
    assert!(peak < p.v_supply, "peak PI output {peak} V");
    // but a 1.5 m/s straight command does saturate and stays below it
    let mut u = robot(p, 0.0, Command::new(1.5, 0.0));
    u.step(5.0);
    let v = u.body_velocity().v;
    assert!(v > 1.0 && v < 1.2, "saturated top speed {v}");
}

#[test]
fn steady_state_tracks_the_reference() {
    let p = UgvParams::ana2();
    let mut u = robot(p.clone(), 0.2, Command::new(0.3, 0.0));
    u.step(3.0);
    let b = u.body_velocity();
    assert!((b.v - 0.3).abs() < 1e-3, "v = {}", b.v);
    u.step(17.0);
    let b = u.body_velocity();
    assert!((b.v - 0.3).abs() < 1e-9, "v = {}", b.v);
    // torque balance: N_a K_t i = b_motor N_a^2 w; voltage: V = R i + K_e N_a w
    let w = u.state.w_r;
    let i_ss = p.b_motor * p.n_a * w / p.k_t;
    assert!(
        (u.state.i_r - i_ss).abs() < 1e-9 * i_ss.max(1e-3),
        "i {} vs {i_ss}",
        u.state.i_r
    );
    let v_ss = p.r_motor * i_ss + p.k_e * p.n_a * w;
    assert!((pi_voltages(&u)[0] - v_ss).abs() < 1e-8);
    // distance covered: 20 s at 0.3 m/s minus the lag tau (first-order system)
    let dist = u.state.x.hypot(u.state.y);
    assert!(
        (dist - 0.3 * (20.0 - T63_TARGET)).abs() < 2e-3,
        "dist {dist}"
    );
}

#[test]
fn straight_line_is_symmetric() {
    let phi0 = 0.7;
    let mut u = robot(UgvParams::ana2(), phi0, Command::new(0.3, 0.0));
    for k in 0..200 {
        u.step(0.01 + 1e-4 * k as f64);
        assert_eq!(u.state.w_r, u.state.w_l);
        assert_eq!(u.state.i_r, u.state.i_l);
        assert_eq!(u.body_velocity().omega, 0.0);
        assert_eq!(u.pose().phi, phi0);
    }
    let p = u.pose();
    assert!(p.x > 0.5);
    assert!((p.y - p.x * phi0.tan()).abs() < 1e-12, "{p:?}");
    // heading along x: y stays exactly 0
    let mut u = robot(UgvParams::ana2(), 0.0, Command::new(0.3, 0.0));
    u.step(4.0);
    assert_eq!(u.pose().y, 0.0);
    assert!(u.pose().x > 1.0);
}

#[test]
fn positive_omega_turns_left() {
    let mut u = robot(UgvParams::ana2(), 0.0, Command::new(0.2, 1.0));
    u.step(2.0);
    let p = u.pose();
    assert!(p.phi > 1.0 && p.phi < 2.0, "{p:?}");
    assert!(p.y > 0.05 && p.x > 0.1, "{p:?}");
    assert!(u.state.w_r > u.state.w_l);
    let b = u.body_velocity();
    assert!(
        (b.omega - 1.0).abs() < 0.02 && (b.v - 0.2).abs() < 0.02,
        "{b:?}"
    );
    // and the mirror command turns right by the same amount (up to the gyroscopic
    // coupling, which is even in omega for v and odd for omega)
    let mut m = robot(UgvParams::ana2(), 0.0, Command::new(0.2, -1.0));
    m.step(2.0);
    let q = m.pose();
    assert!((q.phi + p.phi).abs() < 1e-12 && (q.y + p.y).abs() < 1e-12);
    assert!((q.x - p.x).abs() < 1e-12);
    // steady turn: the yaw rate settles at the reference (integral action)
    u.step(8.0);
    assert!((u.body_velocity().omega - 1.0).abs() < 1e-4);
}

#[test]
fn energy_is_conserved_with_the_drive_off_and_no_damping() {
    let mut p = UgvParams::ana2();
    p.b_motor = 0.0;
    let mut u = Ugv::new(p, Pose::new(0.0, 0.0, 0.3));
    u.set_drive_off(true);
    u.state.w_r = 25.0;
    u.state.w_l = 5.0;
    let e0 = u.kinetic_energy();
    let v0 = u.body_velocity();
    u.step(5.0);
    let e1 = u.kinetic_energy();
    assert!((e1 / e0 - 1.0).abs() < 1e-10, "E {e0} -> {e1}");
    // the gyroscopic terms did act: energy moved from yaw into translation
    let v1 = u.body_velocity();
    assert!(
        v1.v > v0.v * (1.0 + 1e-3) && v1.omega < v0.omega,
        "{v0:?} -> {v1:?}"
    );
    assert_eq!((u.state.i_r, u.state.z_r), (0.0, 0.0));
}

#[test]
fn energy_lost_with_the_drive_off_equals_damping_work() {
    let p = UgvParams::ana2();
    let c = p.b_motor * p.n_a * p.n_a;
    let mut u = Ugv::new(p, Pose::default());
    u.set_drive_off(true);
    u.state.w_r = 25.0;
    u.state.w_l = -5.0;
    let e0 = u.kinetic_energy();
    let power = |u: &Ugv| c * (u.state.w_r.powi(2) + u.state.w_l.powi(2));
    // Simpson's rule on a 1 ms grid
    let (h, n) = (1e-3, 2000);
    let mut work = power(&u);
    for k in 1..=n {
        u.step(h);
        let wgt = if k == n {
            1.0
        } else if k % 2 == 1 {
            4.0
        } else {
            2.0
        };
        work += wgt * power(&u);
    }
    work *= h / 3.0;
    let e1 = u.kinetic_energy();
    assert!(e1 < 0.5 * e0, "damping too weak to test: {e0} -> {e1}");
    assert!(
        ((e0 - e1) - work).abs() < 1e-6 * e0,
        "lost {} vs work {work}",
        e0 - e1
    );
}

#[test]
fn integrator_converges_independently_of_dt() {
    let cmds = [
        Command::new(0.25, 1.5),
        Command::new(0.4, -0.8),
        Command::new(0.0, 0.0),
    ];
    let mut coarse = robot(UgvParams::ana2(), 0.1, cmds[0]);
    let mut fine = coarse.clone();
    let mut odd = coarse.clone();
    for cmd in cmds {
        coarse.set_command(cmd);
        fine.set_command(cmd);
        odd.set_command(cmd);
        coarse.step(1.0);
        for _ in 0..100_000 {
            fine.step(1e-5);
        }
        let mut t = 0.0;
        let mut k = 0;
        while t < 1.0 {
            let dt = (0.0137 + 0.0011 * (k % 7) as f64).min(1.0 - t);
            odd.step(dt);
            t += dt;
            k += 1;
        }
        let d = max_state_diff(&coarse.state, &fine.state);
        assert!(d < 1e-6, "step(1) vs 1e5 x step(1e-5): {d}");
        let d = max_state_diff(&odd.state, &fine.state);
        assert!(d < 1e-6, "irregular steps vs fine: {d}");
        // the test is sensitive: a 1 mm/s error in the command shows
        assert!(coarse.state.w_r.abs() + coarse.state.x.abs() > 1e-3);
    }
}

#[test]
fn huge_tiny_and_invalid_dt() {
    let mut u = robot(UgvParams::ana2(), 0.0, Command::new(0.3, 0.5));
    for _ in 0..1000 {
        u.step(1e-12);
    }
    let before = u.state;
    for dt in [0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        u.step(dt);
        assert_eq!(u.state, before);
    }
    u.step(1e-9);
    assert!(u.state.i_r > before.i_r);
    u.step(100.0);
    let x = dynamics::state_vec(&u.state);
    assert!(x.iter().all(|v| v.is_finite()), "{:?}", u.state);
    let b = u.body_velocity();
    assert!(
        (b.v - 0.3).abs() < 1e-6 && (b.omega - 0.5).abs() < 1e-6,
        "{b:?}"
    );
    // a very stiff, very light motor variant does not blow up either
    let mut p = UgvParams::ana2();
    p.l_motor = 1e-7;
    p.j_motor = 1e-12;
    p.m_c = 0.1;
    p.i_c = 1e-3;
    p.validate().unwrap();
    let mut u = robot(p, 0.0, Command::new(0.3, 0.0));
    u.step(0.5);
    u.step(1e-6);
    u.step(2.5);
    assert!(
        (u.body_velocity().v - 0.3).abs() < 1e-3,
        "{:?}",
        u.body_velocity()
    );
}

#[test]
fn non_finite_commands_are_held_as_stop() {
    let mut u = robot(UgvParams::ana2(), 0.0, Command::new(f64::NAN, 0.0));
    assert_eq!(u.command(), Command::STOP);
    u.set_command(Command::new(0.1, f64::INFINITY));
    assert_eq!(u.command(), Command::STOP);
    u.step(1.0);
    assert_eq!(u.pose(), Pose::new(0.0, 0.0, 0.0));
}

#[test]
fn pose_and_body_velocity_formulas() {
    let p = UgvParams::ana2();
    let mut u = Ugv::new(p.clone(), Pose::new(1.0, 2.0, 0.5));
    u.state.th_r = 3.0;
    u.state.th_l = 1.0;
    u.state.w_r = 10.0;
    u.state.w_l = 6.0;
    let pose = u.pose();
    assert_eq!((pose.x, pose.y), (1.0, 2.0));
    assert!((pose.phi - (0.5 + p.r / (2.0 * p.b1) * 2.0)).abs() < 1e-15);
    let b = u.body_velocity();
    assert!((b.v - p.r * 8.0).abs() < 1e-15);
    assert!((b.omega - p.r * 4.0 / (2.0 * p.b1)).abs() < 1e-15);
    assert_eq!(u.wheel_speeds(), [10.0, 6.0]);
}

#[test]
fn t_ugv_grows_with_mass_and_falls_with_motor_constant() {
    let base = UgvParams::ana2();
    let by_mass: Vec<f64> = [1.5, 5.0, 10.0, 15.5]
        .iter()
        .map(|&m| response_time(&base.with_mass(m), 0.5))
        .collect();
    assert!(by_mass.windows(2).all(|w| w[1] > w[0]), "{by_mass:?}");
    let by_km: Vec<f64> = [0.25e-3, 0.5e-3, 1.0e-3, 2.0e-3]
        .iter()
        .map(|&k| response_time(&base.with_motor_constant(k), 0.5))
        .collect();
    assert!(by_km.windows(2).all(|w| w[1] < w[0]), "{by_km:?}");
    assert!(by_km
        .iter()
        .chain(&by_mass)
        .all(|t| t.is_finite() && *t > 0.0));
}

#[test]
fn response_time_edge_cases() {
    let p = UgvParams::ana2();
    assert_eq!(response_time(&p, 0.0), 0.0);
    assert!(response_time(&p, f64::NAN).is_nan());
    assert_eq!(response_time(&p, 1.5), f64::INFINITY);
    let a = response_time(&p, 0.3);
    let b = response_time(&p, 0.6);
    assert!(a < b && b < response_time(&p, 0.9));
    // linear in the step amplitude (no saturation, omega = 0)
    assert!((step_response_time(&p, 0.5, -0.2) - response_time(&p, 0.5)).abs() < 1e-9);
}

/// Within half a unit of the last digit docs/UGV.md prints `shown` with (`unit`).
#[track_caller]
fn shown(what: &str, x: f64, shown: f64, unit: f64) {
    assert!(
        (x - shown).abs() <= 0.5 * unit,
        "{what}: {x} is not the documented {shown}"
    );
}

/// The figures docs/UGV.md gives, re-measured to the digits it prints them with.
#[test]
fn the_figures_of_ugv_md() {
    let p = UgvParams::ana2();
    shown("tau_m", mechanical_time_constant(&p), 0.18449, 1e-5);
    let (kp, ki) = calibrate_pi(&p, T63_TARGET);
    shown("kp", kp, 0.6438958999, 1e-10);
    shown("ki", ki, 3.4902163557, 1e-10);
    shown("t63", response_time(&p, 0.632), 0.27560, 1e-5);
    shown("t50", response_time(&p, 0.5), 0.19114, 1e-5);
    let r = step_response(&p, 0.1, 1e-3, 3.0);
    let worst = r
        .iter()
        .map(|&(t, y)| (y - (1.0 - (-t / T63_TARGET).exp())).abs())
        .fold(0.0, f64::max);
    let peak = r.iter().map(|x| x.1).fold(0.0, f64::max);
    shown("max deviation from first order", worst, 9.7e-4, 1e-5);
    assert!(peak < 1.0, "overshoot: peak {peak}");
    shown("peak at 3 s", peak, 0.99998, 1e-5);
    let mut u = robot(p.clone(), 0.0, Command::new(1.0, 0.0));
    let mut vmax: f64 = 0.0;
    for _ in 0..3000 {
        u.step(1e-3);
        vmax = vmax.max(pi_voltages(&u)[0]);
    }
    shown("peak PI output of a 1 m/s step", vmax, 26.74, 0.01);
    let mut u = robot(p.clone(), 0.0, Command::new(5.0, 0.0));
    u.step(10.0);
    shown("saturated top speed", u.body_velocity().v, 1.12, 0.01);
    let mut h = p.clone();
    h.kp = 0.45;
    h.ki = 4.5;
    let r = step_response(&h, 0.1, 1e-3, 3.0);
    let peak = r.iter().map(|x| x.1).fold(0.0, f64::max);
    shown("hand-tuned t63", response_time(&h, 0.632), 0.2593, 1e-4);
    shown("hand-tuned t50", response_time(&h, 0.5), 0.1957, 1e-4);
    shown("hand-tuned overshoot", peak - 1.0, 0.022, 1e-3);
    for (m, t) in [
        (1.5, 0.1909),
        (1.5625, 0.1911),
        (5.0, 0.2037),
        (10.0, 0.2210),
        (15.5, 0.2390),
    ] {
        shown(
            &format!("T_UGV at M = {m}"),
            response_time(&p.with_mass(m), 0.5),
            t,
            1e-4,
        );
    }
    for (k, t) in [
        (0.25e-3, 0.7178),
        (0.5e-3, 0.4476),
        (1.0e-3, 0.2850),
        (1.5e-3, 0.2256),
        (2.0e-3, 0.1978),
        (2.2179e-3, 0.1911),
    ] {
        let p = p.with_motor_constant(k);
        shown(
            &format!("T_UGV at K_m = {k}"),
            response_time(&p, 0.5),
            t,
            1e-4,
        );
    }
    // Integrator error (shipped: split + graded) against 10^5 steps of 10 us.
    for (h_test, err) in [(1e-3f64, 4.2e-8), (5e-4, 5.7e-8), (2.5e-4, 1.9e-8)] {
        let mut a = robot(p.clone(), 0.1, Command::new(0.25, 1.5));
        let mut f = a.clone();
        let n = (1.0 / h_test).round() as usize;
        for _ in 0..n {
            a.step(h_test);
        }
        for _ in 0..100_000 {
            f.step(1e-5);
        }
        let e = max_state_diff(&a.state, &f.state);
        shown(
            &format!("state error after 1 s at h = {h_test}"),
            e,
            err,
            1e-9,
        );
    }
}
