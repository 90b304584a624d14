//! Model-based Feedback Preprocessor ("Beyond the dissertation"): instead of the FP's
//! constant-velocity unicycle, run the full UGV model (`crate::ugv::Ugv`, the plant's own
//! physics) forward over `tau_hat` from the reported state, under the command the robot
//! is holding meanwhile.
//!
//! Why the held command is the whole "command in flight": in the stop-and-wait loop
//! (`docs/PROTOCOL.md`) a sample leaves the plant at the first tick after the previous
//! command landed, and the next command lands one RTT later; in between the robot holds the
//! command it reports as `applied`. So the prediction needs only the state at the sample.
//!
//! State reconstruction from a sensor packet: pose `(x, y, phi)` and wheel speeds are
//! measured. The armature currents and PI integrator states are not; we take the PI
//! integrator as holding the steady-state voltage for the present wheel speed
//! (`V_ss = R i_ss + K_e N_a w`, `i_ss = b_motor N_a w / K_t`, i.e. the wheel had settled
//! before the latest command change, exactly right right after a step and a good
//! approximation in between) and the current at `i_ss` (it settles in L/R = 0.27 ms
//! anyway). The model then captures the motor lag the unicycle FP ignores: the wheel
//! speeds converge towards the held command's with the PI loop's dynamics.

use crate::geom::{Command, Pose};
use crate::ugv::{DiffDrive, Ugv, UgvParams};

/// Reconstruct the robot's state from a sensor packet (see the module doc).
pub fn reconstruct(params: &UgvParams, pose: Pose, measured: Command) -> Ugv {
    let p = params;
    let [w_r, w_l] = DiffDrive::of(p).wheel_speeds(measured);
    let mut ugv = Ugv::new(p.clone(), pose);
    let settle = |w: f64| {
        let i = p.b_motor * p.n_a * w / p.k_t;
        let v_ss = p.r_motor * i + p.k_e * p.n_a * w;
        (i, v_ss / p.ki)
    };
    let (i_r, z_r) = settle(w_r);
    let (i_l, z_l) = settle(w_l);
    let s = &mut ugv.state;
    (s.w_r, s.w_l, s.i_r, s.i_l, s.z_r, s.z_l) = (w_r, w_l, i_r, i_l, z_r, z_l);
    ugv
}

/// Longest prediction horizon (s): the model is never run further (the protocol's RTO
/// ceiling is 1 s; 5 s covers any delay law a run can finish under).
pub const MAX_HORIZON: f64 = 5.0;

/// The pose after `tau` seconds of holding `applied`, by the full model. Identity for
/// `tau <= 0`, non-finite input, or a non-finite result.
pub fn model_predict(
    params: &UgvParams,
    pose: Pose,
    measured: Command,
    applied: Command,
    tau: f64,
) -> Pose {
    predict_through(params, pose, measured, applied, [], tau)
}

/// The pose `tau` seconds after a sample of `pose` moving at `measured` while holding
/// `applied`, by the full robot model, with each command of `schedule` taking over at its
/// offset (s after the sample, in order; offsets before 0 act from the sample, offsets
/// past `tau` not at all). With an empty schedule this is exactly
/// [`model_predict`]. Identity for `tau <= 0`, non-finite input, or
/// a non-finite result.
pub fn predict_through(
    params: &UgvParams,
    pose: Pose,
    measured: Command,
    applied: Command,
    schedule: impl IntoIterator<Item = (f64, Command)>,
    tau: f64,
) -> Pose {
    let finite = pose.is_finite() && measured.is_finite() && applied.is_finite();
    if !(finite && tau.is_finite()) || tau <= 0.0 {
        return pose;
    }
    let tau = tau.min(MAX_HORIZON);
    let mut ugv = reconstruct(params, pose, measured);
    ugv.set_command(applied);
    let mut at = 0.0;
    for (offset, cmd) in schedule {
        if !offset.is_finite() || offset >= tau {
            break;
        }
        if offset > at {
            ugv.step(offset - at);
            at = offset;
        }
        ugv.set_command(cmd);
    }
    ugv.step(tau - at);
    let out = ugv.pose();
    if out.is_finite() {
        out
    } else {
        pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gsm::fp_predict;

    #[test]
    fn settled_robot_is_predicted_like_the_unicycle() {
        // A robot that has settled on a command keeps it: the model and the unicycle agree.
        let p = UgvParams::ana2();
        let cmd = Command::new(0.3, 0.6);
        let mut ugv = Ugv::new(p.clone(), Pose::new(0.0, 0.0, 0.2));
        ugv.set_command(cmd);
        ugv.step(5.0);
        let (pose, vel) = (ugv.pose(), ugv.body_velocity());
        let m = model_predict(&p, pose, vel, cmd, 0.25);
        let u = fp_predict(pose, vel, 0.25);
        // And both agree with the true plant run on for 0.25 s.
        ugv.step(0.25);
        let t = ugv.pose();
        assert!(
            (m.x - t.x).abs() < 2e-3 && (m.y - t.y).abs() < 2e-3,
            "{m:?} {t:?}"
        );
        assert!(
            (u.x - t.x).abs() < 2e-3 && (u.y - t.y).abs() < 2e-3,
            "{u:?} {t:?}"
        );
    }

    #[test]
    fn after_a_step_the_model_beats_the_unicycle() {
        // Robot settled at 0.1 m/s straight, then commanded 0.45 m/s with a turn: the
        // unicycle at the measured speed undershoots, the model follows the motor lag.
        let p = UgvParams::ana2();
        let mut ugv = Ugv::new(p.clone(), Pose::default());
        ugv.set_command(Command::new(0.1, 0.0));
        ugv.step(5.0);
        let new = Command::new(0.45, 1.5);
        ugv.set_command(new);
        ugv.step(0.01);
        let (pose, vel) = (ugv.pose(), ugv.body_velocity());
        let tau = 0.3;
        let m = model_predict(&p, pose, vel, new, tau);
        let u = fp_predict(pose, vel, tau);
        let r = fp_predict(pose, new, tau);
        ugv.step(tau);
        let t = ugv.pose();
        let err = |a: Pose| ((a.x - t.x).powi(2) + (a.y - t.y).powi(2)).sqrt();
        assert!(
            err(m) < 0.25 * err(u),
            "model {} unicycle {}",
            err(m),
            err(u)
        );
        assert!(
            err(m) < 0.25 * err(r),
            "model {} reference {}",
            err(m),
            err(r)
        );
    }

    #[test]
    fn degenerate_inputs_return_pose() {
        let p = UgvParams::ana2();
        let pose = Pose::new(1.0, 2.0, 0.5);
        let c = Command::new(0.2, 0.0);
        assert_eq!(model_predict(&p, pose, c, c, 0.0), pose);
        assert_eq!(model_predict(&p, pose, c, c, f64::NAN), pose);
        assert_eq!(
            model_predict(&p, pose, Command::new(f64::NAN, 0.0), c, 0.2),
            pose
        );
    }
}
