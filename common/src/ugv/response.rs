//! Wheel-speed step responses: the UGV response time `T_UGV` of Chapter IV and the PI
//! calibration to Chapter II's 0.2756 s first-order time constant.
//!
//! Every measurement simulates the full model (motors, PI, chassis) of a robot at rest
//! given a straight-line step `v_ref = v_step`, `omega_ref = 0`, so both wheels get the
//! same reference `w_ref = v_step / r`, and reads the right wheel's speed.

use super::{Ugv, UgvParams};
use proto::geom::{Command, Pose};

/// Chapter II's wheel-speed time constant (s): 63.2 % of a step at this time.
pub const T63_TARGET: f64 = 0.2756;
/// Step amplitude used by [`response_time`] (m/s); far from the voltage limit.
pub const RESPONSE_STEP_V: f64 = 0.1;
/// Sampling period of the response measurements (s); crossings are interpolated linearly
/// (interpolation error below 1e-6 s).
const SAMPLE_DT: f64 = 1e-3;
/// Largest number of samples [`step_response`] returns.
pub const MAX_SAMPLES: usize = 10_000_000;
/// Longest simulated response (s) before a measurement gives up.
const T_MAX: f64 = 120.0;

/// Time (s) for the wheel speed to reach `fraction` of a straight-line step reference of
/// [`RESPONSE_STEP_V`] (e.g. 0.5 for `T_UGV`, 0.632 for the time constant).
/// `fraction <= 0` gives 0; `f64::INFINITY` if not reached within 120 s; NaN for NaN input
/// or a diverging simulation.
pub fn response_time(params: &UgvParams, fraction: f64) -> f64 {
    step_response_time(params, fraction, RESPONSE_STEP_V)
}

/// As [`response_time`], with the step amplitude `v_step` (m/s, nonzero) given.
pub fn step_response_time(params: &UgvParams, fraction: f64, v_step: f64) -> f64 {
    if fraction.is_nan() || !(v_step.is_finite() && v_step != 0.0) {
        return f64::NAN;
    }
    if fraction <= 0.0 {
        return 0.0;
    }
    let w_ref = v_step / params.r;
    let mut ugv = Ugv::new(params.clone(), Pose::default());
    ugv.set_command(Command::new(v_step, 0.0));
    let mut t = 0.0;
    let mut prev = 0.0;
    let steps = (T_MAX / SAMPLE_DT) as usize;
    for k in 1..=steps {
        ugv.step(SAMPLE_DT);
        let y = ugv.state.w_r / w_ref;
        if !y.is_finite() {
            return f64::NAN;
        }
        let t_now = k as f64 * SAMPLE_DT;
        if y >= fraction {
            return t + SAMPLE_DT * (fraction - prev) / (y - prev);
        }
        prev = y;
        t = t_now;
    }
    f64::INFINITY
}

/// The normalised wheel-speed step response `w_r(t) / w_ref` sampled every `dt` up to
/// `t_end` (both s), for a straight-line step of `v_step` (m/s). `(t, y)` pairs starting at
/// `(0, 0)`, at most [`MAX_SAMPLES`] more (none for non-positive `dt` or `t_end`).
pub fn step_response(params: &UgvParams, v_step: f64, dt: f64, t_end: f64) -> Vec<(f64, f64)> {
    let w_ref = v_step / params.r;
    let mut ugv = Ugv::new(params.clone(), Pose::default());
    ugv.set_command(Command::new(v_step, 0.0));
    let n = if dt > 0.0 && t_end > 0.0 {
        (t_end / dt).round().min(MAX_SAMPLES as f64) as usize
    } else {
        0
    };
    let mut out = Vec::with_capacity(n + 1);
    out.push((0.0, 0.0));
    for k in 1..=n {
        ugv.step(dt);
        out.push((k as f64 * dt, ugv.state.w_r / w_ref));
    }
    out
}

/// Open-loop mechanical time constant (s) of the straight-line mode with the current
/// quasi-static: per-wheel effective inertia `M_v r^2 / 2` over the per-wheel damping
/// `(b_motor + K_t K_e / R) N_a^2` (viscous + back-EMF through the armature resistance).
pub fn mechanical_time_constant(p: &UgvParams) -> f64 {
    let spin = p.i_w + p.j_motor * p.n_a * p.n_a;
    let m_v = p.m_c + 2.0 * p.m_w + 2.0 * spin / (p.r * p.r);
    let inertia = m_v * p.r * p.r / 2.0;
    let damping = (p.b_motor + p.k_t * p.k_e / p.r_motor) * p.n_a * p.n_a;
    inertia / damping
}

/// PI gains `(kp, ki)` giving a first-order-like wheel-speed step response that reaches
/// 63.2 % at `tau_target` seconds.
///
/// Criterion: the PI zero cancels the mechanical pole, `ki/kp = 1/tau_m`
/// ([`mechanical_time_constant`]). Were the current instantaneous, the closed loop would
/// then be exactly first order with time constant `tau_m / (kp K)` (`K` the DC gain from
/// volts to wheel speed): no overshoot, 63.2 % at one time constant. `kp` is then found by
/// bisection (in `log kp`) on the 63.2 % time measured on the full simulated model, so the
/// electrical lag and chassis are accounted for. Returns NaNs if no bracket is found.
pub fn calibrate_pi(params: &UgvParams, tau_target: f64) -> (f64, f64) {
    let tau_m = mechanical_time_constant(params);
    let ratio = 1.0 / tau_m;
    let dc_gain = (params.k_t * params.n_a / params.r_motor)
        / ((params.b_motor + params.k_t * params.k_e / params.r_motor) * params.n_a * params.n_a);
    let kp0 = tau_m / (tau_target * dc_gain);
    if !(kp0.is_finite() && kp0 > 0.0 && tau_target > 0.0) {
        return (f64::NAN, f64::NAN);
    }
    let t63 = |kp: f64| {
        let mut p = params.clone();
        p.kp = kp;
        p.ki = kp * ratio;
        step_response_time(&p, 0.632, RESPONSE_STEP_V)
    };
    // t63 decreases with kp; bracket [lo, hi] with t63(lo) > target > t63(hi).
    let (mut lo, mut hi) = (kp0 / 2.0, kp0 * 2.0);
    for _ in 0..20 {
        if t63(lo) > tau_target {
            break;
        }
        lo /= 2.0;
    }
    for _ in 0..20 {
        if t63(hi) < tau_target {
            break;
        }
        hi *= 2.0;
    }
    if !(t63(lo) > tau_target && t63(hi) < tau_target) {
        return (f64::NAN, f64::NAN);
    }
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if t63(mid) > tau_target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi / lo - 1.0 < 1e-10 {
            break;
        }
    }
    let kp = (lo * hi).sqrt();
    (kp, kp * ratio)
}
