//! The UGV (plant) model (`docs/UGV.md`; dissertation Appendix A): two DC motors with PI
//! wheel-speed loops driving a nonholonomic differential-drive chassis. 10 states.
//!
//! # Signal chain (per wheel; right shown)
//!
//! 1. Command to wheel references: `w_r,ref = (v_ref + b1 omega_ref)/r`,
//!    `w_l,ref = (v_ref - b1 omega_ref)/r` (rad/s).
//! 2. PI speed loop: `e = w_ref - w`, `z' = e`, `V = clamp(kp e + ki z, +-v_supply)` (V),
//!    with conditional-integration anti-windup (`z' = 0` while the output is saturated and
//!    `e` pushes it further into saturation).
//! 3. Motor: `L i' + R i = V - K_e N_a w`; wheel drive torque
//!    `T = N_a (K_t i - J_motor N_a w' - b_motor N_a w)` (N m, on the wheel axle).
//! 4. Chassis, reduced to body velocities `(v, omega)` of the centre of turn (CT):
//!    `(m + 2 I_w/r^2) v' - m_c d omega^2 = (T_r + T_l)/r`,
//!    `(I + 2 I_w b1^2/r^2) omega' + m_c d omega v = b1 (T_r - T_l)/r`,
//!    `m = m_c + 2 m_w`, `I = I_c + 2 m_w b1^2 + 2 I_m`, `d = -b2`.
//! 5. CT kinematics: `x' = v cos phi`, `y' = v sin phi`, `phi' = omega`.
//!
//! # Sign conventions
//!
//! * World frame: `x, y` in metres, heading `phi` counter-clockwise from +x (rad).
//! * Body frame at the CT (the midpoint of the driving axle): `e1` forward, `e2` to the left.
//!   The right wheel sits at `-b1 e2`, the left at `+b1 e2`.
//! * `omega > 0` is a left (counter-clockwise) turn: the right wheel is then on the outside
//!   and faster, `r w_r = v + b1 omega`, `r w_l = v - b1 omega`; hence
//!   `phi = phi_0 + r/(2 b1) (th_r - th_l)`.
//! * Wheel angles/speeds/currents/torques are positive when they drive the robot forward.
//! * The chassis centre of gravity (CG) is at `d e1` from the CT, `d = -b2 = 0.09 m` for
//!   Ana2 (CG ahead of the axle). `I_c` is the chassis inertia about the CT, so the
//!   parallel-axis theorem requires `I_c >= m_c d^2`.
//!
//! # Reduced dynamics (derivation summary)
//!
//! The CG velocity is `v e1 + d omega e2`, so the chassis kinetic energy is
//! `1/2 m_c v^2 + 1/2 I_c omega^2` with no cross term; wheels (mass `m_w` on the axle at
//! `+-b1 e2`, inertia `I_m` about a diameter, `I_w` about the axle, spinning at
//! `w = (v +- b1 omega)/r`) add `m_w (v^2 + b1^2 omega^2) + I_m omega^2 +
//! I_w (v^2 + b1^2 omega^2)/r^2`. Differentiating the CG velocity in the rotating frame gives
//! the CG acceleration `(v' - d omega^2) e1 + (v omega + d omega') e2`, from which
//! Newton-Euler (or Lagrange with the no-side-slip constraint) yields the two equations of
//! step 4. The gyroscopic pair `-m_c d omega^2` / `+m_c d omega v` does no work
//! (`v * m_c d omega^2 - omega * m_c d omega v = 0`), so with the drive off the only energy
//! change is damping. Virtual power `T_r w_r + T_l w_l` gives the generalised forces
//! `(T_r + T_l)/r` and `b1 (T_r - T_l)/r`.
//!
//! The drive torque contains the rotor term `-J_motor N_a^2 w'`, and `w'` itself follows from
//! `v', omega'` (`w_r' = (v' + b1 omega')/r`, `w_l' = (v' - b1 omega')/r`). This implicit
//! coupling is resolved exactly by moving the reflected rotor inertia to the left-hand
//! side: in wheel coordinates the mass matrix is `[[a, c], [c, a]]`, which `(v, omega)`
//! diagonalise, giving the effective masses
//! `M_v = m + 2 (I_w + J_motor N_a^2)/r^2` and
//! `M_omega = I + 2 (I_w + J_motor N_a^2) b1^2/r^2` (see [`dynamics`]). For Ana2 the reflected
//! rotor inertia (`J_motor N_a^2 = 0.0167 kg m^2` per wheel, i.e. 25.8 kg of equivalent
//! mass) dominates the chassis.
//!
//! # Integration
//!
//! The armature currents have the fast linear decay `-R/L` (0.27 ms). Each current is
//! split into its quasi-static value and a fast deviation, `i = (V - K_e N_a w)/R + q`
//! ([`dynamics`]); [`Ugv::step`] advances with the exponential time-differencing
//! Runge-Kutta scheme ETDRK4 (Cox & Matthews 2002), which integrates the decay of `q`
//! exactly and everything else (mechanics, PI, kinematics) at fourth order, on sub-steps
//! of at most 1 ms that tile `dt` exactly, graded finer for a few milliseconds after each
//! command change ([`integrator`]). Measured accuracy: `docs/UGV.md`.

pub mod dynamics;
pub mod integrator;
mod kinematics;
mod noise;
mod params;
/// A TOML error of `text` as one line without its content ([`params`]).
pub(crate) use params::one_line as params_line;
mod prestep;
pub mod response;

pub use kinematics::DiffDrive;
pub use prestep::Prestep;
pub use response::{calibrate_pi, response_time, step_response_time, T63_TARGET};

use proto::geom::{Command, Pose};
use serde::{Deserialize, Serialize};

/// Errors loading or validating robot parameters.
#[derive(Debug, thiserror::Error)]
pub enum UgvError {
    #[error("robot file: {0}")]
    Parse(String),
    #[error("robot parameter `{name}` = {value} is invalid: {why}")]
    Invalid {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
}

/// Physical and controller parameters of a UGV (SI units; table in `docs/UGV.md`).
///
/// Deserialising fills missing fields from [`UgvParams::ana2`] and rejects unknown fields;
/// use [`UgvParams::from_toml_str`] to also validate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UgvParams {
    /// Half the distance between the driving wheels (m).
    pub b1: f64,
    /// CT to CG distance (m); negative: the CT is behind the CG (`d = -b2`).
    pub b2: f64,
    /// Wheel radius (m).
    pub r: f64,
    /// Mass of each wheel + rotor (kg).
    pub m_w: f64,
    /// Chassis mass (kg).
    pub m_c: f64,
    /// Chassis inertia about the CT (kg m^2).
    pub i_c: f64,
    /// Wheel inertia about a diameter (kg m^2).
    pub i_m: f64,
    /// Wheel inertia about its axle (kg m^2).
    pub i_w: f64,
    /// Armature resistance (ohm).
    pub r_motor: f64,
    /// Armature inductance (H).
    pub l_motor: f64,
    /// Motor viscous damping, motor side (N m s).
    pub b_motor: f64,
    /// Rotor + gear inertia, motor side (kg m^2).
    pub j_motor: f64,
    /// Gear ratio (motor turns per wheel turn).
    pub n_a: f64,
    /// Torque constant (N m/A).
    pub k_t: f64,
    /// Back-EMF constant (V s/rad).
    pub k_e: f64,
    /// PI proportional gain (V s/rad).
    pub kp: f64,
    /// PI integral gain (V/rad).
    pub ki: f64,
    /// Motor supply voltage limit (V), applied to the PI output.
    pub v_supply: f64,
}

/// The 10-element state (`docs/UGV.md`) plus the heading it implies.
///
/// Units: `x, y` m (CT position), `th_*` rad, `w_*` rad/s, `i_*` A, `z_*` rad (integral of
/// the wheel-speed error).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UgvState {
    pub x: f64,
    pub y: f64,
    pub th_r: f64,
    pub th_l: f64,
    pub w_r: f64,
    pub w_l: f64,
    pub i_r: f64,
    pub i_l: f64,
    pub z_r: f64,
    pub z_l: f64,
}

/// A simulated UGV: parameters, state, and the command it is holding (zero-order hold).
#[derive(Debug, Clone)]
pub struct Ugv {
    pub params: UgvParams,
    pub state: UgvState,
    phi0: f64,
    cmd: Command,
    /// Motors open-circuited (no current, no PI): used by the energy-balance tests.
    drive_off: bool,
    /// Time (s) since the held command last changed (drives the integrator's grading).
    since_cmd: f64,
    /// Step weights of recent sub-step lengths (results bit-identical without it).
    weights: integrator::WeightCache,
}

impl Ugv {
    /// A robot at rest at `pose`.
    pub fn new(params: UgvParams, pose: Pose) -> Self {
        Self {
            params,
            state: UgvState {
                x: pose.x,
                y: pose.y,
                ..Default::default()
            },
            phi0: pose.phi,
            cmd: Command::STOP,
            drive_off: false,
            since_cmd: f64::INFINITY,
            weights: integrator::WeightCache::default(),
        }
    }

    /// Hold a new command from now on. A non-finite command is replaced by
    /// [`Command::STOP`] so that it cannot poison the state.
    pub fn set_command(&mut self, cmd: Command) {
        let cmd = if cmd.is_finite() { cmd } else { Command::STOP };
        if cmd != self.cmd {
            self.since_cmd = 0.0;
        }
        self.cmd = cmd;
    }

    /// The command being held.
    pub fn command(&self) -> Command {
        self.cmd
    }

    /// Advance physical time by `dt` seconds (any `dt >= 0`; internal sub-steps as needed).
    /// `dt <= 0`, NaN or infinite `dt` leave the robot unchanged. The cost is proportional
    /// to `dt` (about 0.2 ms of CPU per simulated second for Ana2, release build).
    pub fn step(&mut self, dt: f64) {
        let model = dynamics::Model::new(&self.params, self.phi0, self.cmd, self.drive_off);
        integrator::advance_cached(
            &model,
            &mut self.state,
            dt,
            &mut self.since_cmd,
            &mut self.weights,
        );
    }

    /// Output `y = [x, y, phi]`, `phi = phi_0 + r/(2 b1) (th_r - th_l)` (not wrapped).
    pub fn pose(&self) -> Pose {
        let k = DiffDrive::of(&self.params);
        Pose {
            x: self.state.x,
            y: self.state.y,
            phi: self.phi0 + k.heading(self.state.th_r, self.state.th_l),
        }
    }

    /// Measured wheel speeds `[w_r, w_l]` (rad/s).
    pub fn wheel_speeds(&self) -> [f64; 2] {
        [self.state.w_r, self.state.w_l]
    }

    /// Actual body velocity `(v, omega)` from the wheel speeds:
    /// `v = r (w_r + w_l)/2`, `omega = r (w_r - w_l)/(2 b1)`.
    pub fn body_velocity(&self) -> Command {
        DiffDrive::of(&self.params).body_velocity(self.wheel_speeds())
    }

    /// Kinetic energy of the whole robot (J), including the reflected rotor inertia.
    pub fn kinetic_energy(&self) -> f64 {
        let m = dynamics::Model::new(&self.params, self.phi0, self.cmd, self.drive_off);
        let b = self.body_velocity();
        0.5 * m.m_v * b.v * b.v + 0.5 * m.m_omega * b.omega * b.omega
    }

    /// Open-circuit the motors (test helper): currents and PI states stay zero, no torque
    /// but viscous damping acts on the wheels.
    #[cfg(test)]
    pub(crate) fn set_drive_off(&mut self, off: bool) {
        self.drive_off = off;
        if off {
            self.state.i_r = 0.0;
            self.state.i_l = 0.0;
            self.state.z_r = 0.0;
            self.state.z_l = 0.0;
        }
    }
}

pub use noise::OdometryDrift;

/// Camera measurement noise (Chapter II): uniform in [-pos, pos] m on x, y and
/// [-heading, heading] rad on phi. Deterministic for a seed.
#[derive(Debug, Clone)]
pub struct CameraNoise {
    pub pos: f64,
    pub heading: f64,
    rng: rand_chacha::ChaCha8Rng,
}

#[cfg(test)]
mod tests;
