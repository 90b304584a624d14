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
//! measured. The armature currents and PI integrator states are not; we take the wheels as
//! settled at the present body velocity: the current gives the torque that holds the wheel
//! speed against the motor's damping and the chassis's gyroscopic load (`m_c d omega^2`
//! along, `m_c d omega v` about the axis; `crate::ugv`'s reduced dynamics with
//! `v' = omega' = 0`), and the PI integrator holds the voltage that drives that current
//! (`V_ss = R i_ss + K_e N_a w`, no speed error once settled). This is exact in a steady
//! turn and right after a step, and a good approximation in between (the current settles
//! in L/R = 0.27 ms anyway). Leaving the load out costs about 3 mrad of heading over a
//! 0.6 s horizon in a 0.5 rad/s turn (the test `a_settled_turn_is_reconstructed_exactly`).
//! The model then captures the motor lag the unicycle FP ignores: the wheel speeds
//! converge towards the held command's with the PI loop's dynamics.

use crate::ugv::{DiffDrive, Ugv, UgvParams};
use proto::geom::{Command, Pose};

/// Reconstruct the robot's state from a sensor packet (see the module doc).
pub fn reconstruct(params: &UgvParams, pose: Pose, measured: Command) -> Ugv {
    let p = params;
    let drive = DiffDrive::of(p);
    let [w_r, w_l] = drive.wheel_speeds(measured);
    let mut ugv = Ugv::new(p.clone(), pose);
    // The wheel torques that hold the body velocity steady against the chassis's
    // gyroscopic pair (`crate::ugv::dynamics::Model::body_accel` with `v' = omega' = 0`):
    // `T_r + T_l = -r m_c d omega^2`, `T_r - T_l = r m_c d omega v / b1`, `d = -b2`.
    let (v, omega) = (measured.v, measured.omega);
    let mcd = p.m_c * -p.b2;
    let sum = -p.r * mcd * omega * omega;
    let diff = p.r * mcd * omega * v / drive.b1();
    let settle = |w: f64, load: f64| {
        // Drive torque `N_a K_t i - b_motor N_a^2 w` = the load; the PI then holds
        // `V = R i + K_e N_a w` in its integrator (no error once settled).
        let i = (load + p.b_motor * p.n_a * p.n_a * w) / (p.n_a * p.k_t);
        let v_ss = p.r_motor * i + p.k_e * p.n_a * w;
        (i, v_ss / p.ki)
    };
    let (i_r, z_r) = settle(w_r, 0.5 * (sum + diff));
    let (i_l, z_l) = settle(w_l, 0.5 * (sum - diff));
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
    fn a_settled_turn_is_reconstructed_exactly() {
        // In a steady turn the wheels carry the chassis's gyroscopic load: the PI
        // integrators and currents that hold it are part of the reconstruction, so the
        // model run on from the packet's state is the plant run on (0.6 s, within 1e-8).
        // Without the load the heading drifts by about 3 mrad over 0.6 s.
        let p = UgvParams::ana2();
        for cmd in [
            Command::new(0.25, 0.5),
            Command::new(0.2, -0.5),
            Command::new(0.15, 0.6),
            Command::new(0.45, 0.0),
        ] {
            let mut ugv = Ugv::new(p.clone(), Pose::new(0.3, -0.1, 0.2));
            ugv.set_command(cmd);
            ugv.step(5.0);
            let (pose, vel) = (ugv.pose(), ugv.body_velocity());
            let rebuilt = reconstruct(&p, pose, vel).state;
            let s = &ugv.state;
            for (a, b) in [
                (rebuilt.z_r, s.z_r),
                (rebuilt.z_l, s.z_l),
                (rebuilt.i_r, s.i_r),
                (rebuilt.i_l, s.i_l),
            ] {
                // Currents within 1e-6 A: the plant's hold the fast deviation q too.
                assert!((a - b).abs() < 1e-6, "{cmd:?}: {a} against {b}");
            }
            let m = model_predict(&p, pose, vel, cmd, 0.6);
            ugv.step(0.6);
            let t = ugv.pose();
            assert!((m.phi - t.phi).abs() < 1e-8, "{cmd:?}: {m:?} {t:?}");
            assert!((m.x - t.x).hypot(m.y - t.y) < 1e-8, "{cmd:?}: {m:?} {t:?}");
        }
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
