//! The right-hand side of the 10-state UGV model, in the form the exponential integrator
//! wants.
//!
//! The armature current is split into its quasi-static value and a fast deviation,
//! `i = i_qs + q`, `i_qs = (V - K_e N_a w)/R` (the current that would flow were `L = 0`).
//! Then `L i' = V - K_e N_a w - R i` becomes
//! `q' = -(R/L) q - i_qs'`, `i_qs' = (V' - K_e N_a w')/R`, where `V' = -kp w' + ki z'`
//! (0 while saturated; the references are constant during a step). The stiff part is now
//! the pure decay `-(R/L) q` ([`Model::lambda`]), and its forcing `-i_qs'` is slow and
//! small, which avoids the stiff order reduction of exponential Runge-Kutta schemes when
//! the whole current is the stiff variable (error 30x smaller at 1 ms, see
//! `docs/UGV.md`). Everything else is [`Model::rhs`].
//!
//! Integration vector order ([`X`]): `[x, y, th_r, th_l, w_r, w_l, q_r, q_l, z_r, z_l]`;
//! [`Model::to_x`] / [`Model::from_x`] convert from / to [`UgvState`] (which holds `i`).

use super::{DiffDrive, UgvParams, UgvState};
use nalgebra::SVector;
use proto::geom::Command;

/// The integration vector, order `[x, y, th_r, th_l, w_r, w_l, q_r, q_l, z_r, z_l]`.
pub type X = SVector<f64, 10>;

/// Indices of the two current deviations `q = i - i_qs` in [`X`] (the stiff components).
pub const I_R: usize = 6;
pub const I_L: usize = 7;

/// Coefficients derived once per [`super::Ugv::step`] from the parameters and the held
/// command.
#[derive(Debug, Clone, Copy)]
pub struct Model {
    /// Initial heading (rad).
    pub phi0: f64,
    /// Wheel radius `r` and half track `b1` (`super::DiffDrive`).
    pub drive: DiffDrive,
    /// Effective translational mass, reflected rotor inertia included (kg):
    /// `m_c + 2 m_w + 2 (I_w + J_motor N_a^2)/r^2`.
    pub m_v: f64,
    /// Effective yaw inertia about the CT, reflected rotor inertia included (kg m^2):
    /// `I_c + 2 m_w b1^2 + 2 I_m + 2 (I_w + J_motor N_a^2) b1^2/r^2`.
    pub m_omega: f64,
    /// `m_c d` with `d = -b2` (kg m).
    pub mcd: f64,
    /// Wheel-side torque per amp `N_a K_t` (N m/A).
    pub torque_per_amp: f64,
    /// Wheel-side viscous damping `b_motor N_a^2` (N m s).
    pub damping: f64,
    /// Wheel-side back-EMF constant `K_e N_a` (V s/rad).
    pub emf: f64,
    /// `1/R` (1/ohm).
    pub inv_res: f64,
    /// `1/r`, `1/M_v`, `1/M_omega` (multiplications are cheaper than divisions).
    pub inv_radius: f64,
    pub inv_m_v: f64,
    pub inv_m_omega: f64,
    /// The stiff eigenvalue `-R/L` of the current (1/s).
    pub lambda: f64,
    pub kp: f64,
    pub ki: f64,
    pub v_supply: f64,
    /// Wheel-speed references `[w_r,ref, w_l,ref]` (rad/s).
    pub w_ref: [f64; 2],
    /// Motors open-circuited: no current, no PI.
    pub drive_off: bool,
    /// Largest internal sub-step (s): 1 ms, less for unusually fast mechanics.
    pub h_max: f64,
}

impl Model {
    pub fn new(p: &UgvParams, phi0: f64, cmd: Command, drive_off: bool) -> Self {
        let rr = p.r * p.r;
        let spin = p.i_w + p.j_motor * p.n_a * p.n_a;
        let m_v = p.m_c + 2.0 * p.m_w + 2.0 * spin / rr;
        let m_omega =
            p.i_c + 2.0 * p.m_w * p.b1 * p.b1 + 2.0 * p.i_m + 2.0 * spin * p.b1 * p.b1 / rr;
        let torque_per_amp = p.n_a * p.k_t;
        let damping = p.b_motor * p.n_a * p.n_a;
        let emf = p.k_e * p.n_a;
        let drive = DiffDrive::of(p);
        let w_ref = drive.wheel_speeds(cmd);
        // Fastest non-stiff rates, per wheel, for the smaller of the two modal inertias
        // (straight: M_v r^2/2, turning: M_omega r^2/(2 b1^2)); the current is taken as
        // quasi-static (its own decay is integrated exactly).
        let j_min = (m_v * rr / 2.0).min(m_omega * rr / (2.0 * p.b1 * p.b1));
        let gain = torque_per_amp / p.r_motor; // N m per volt
        let damp_rate = (damping + gain * (emf + p.kp)) / j_min;
        let int_rate = (gain * p.ki / j_min).sqrt();
        let rate = damp_rate + int_rate;
        let h_max = if rate.is_finite() && rate > 0.0 {
            (0.5 / rate).min(1e-3)
        } else {
            1e-3
        };
        Self {
            phi0,
            drive,
            m_v,
            m_omega,
            mcd: p.m_c * (-p.b2),
            torque_per_amp,
            damping,
            emf,
            inv_res: 1.0 / p.r_motor,
            inv_radius: 1.0 / p.r,
            inv_m_v: 1.0 / m_v,
            inv_m_omega: 1.0 / m_omega,
            lambda: -p.r_motor / p.l_motor,
            kp: p.kp,
            ki: p.ki,
            v_supply: p.v_supply,
            w_ref,
            drive_off,
            h_max,
        }
    }

    /// PI output voltage (saturated), the integrator derivative, and whether the output
    /// is saturated, for one wheel.
    #[inline]
    fn pi(&self, w_ref: f64, w: f64, z: f64) -> (f64, f64, bool) {
        let e = w_ref - w;
        let u = self.kp * e + self.ki * z;
        if u > self.v_supply {
            (self.v_supply, if e > 0.0 { 0.0 } else { e }, true)
        } else if u < -self.v_supply {
            (-self.v_supply, if e < 0.0 { 0.0 } else { e }, true)
        } else {
            (u, e, false)
        }
    }

    /// Quasi-static currents `i_qs = (V - K_e N_a w)/R` of both wheels (0 with the drive
    /// off) given `w_r, w_l, z_r, z_l`.
    #[inline]
    fn i_qs(&self, w_r: f64, w_l: f64, z_r: f64, z_l: f64) -> [f64; 2] {
        if self.drive_off {
            return [0.0, 0.0];
        }
        let (v_r, _, _) = self.pi(self.w_ref[0], w_r, z_r);
        let (v_l, _, _) = self.pi(self.w_ref[1], w_l, z_l);
        [
            (v_r - self.emf * w_r) * self.inv_res,
            (v_l - self.emf * w_l) * self.inv_res,
        ]
    }

    /// Body accelerations `(v', omega')` given body velocities and the wheel torques
    /// *without* the rotor-inertia term (that term is in `m_v`, `m_omega`).
    #[inline]
    pub fn body_accel(&self, v: f64, omega: f64, t_r: f64, t_l: f64) -> (f64, f64) {
        let dv = (self.mcd * omega * omega + (t_r + t_l) * self.inv_radius) * self.inv_m_v;
        let domega = (self.drive.b1() * (t_r - t_l) * self.inv_radius - self.mcd * omega * v)
            * self.inv_m_omega;
        (dv, domega)
    }

    /// Non-stiff part `N(x)` of `x' = Lambda x + N(x)`, `Lambda = diag(0,..,-R/L,-R/L,0,0)`
    /// (vector order of [`X`]).
    #[inline]
    pub fn rhs(&self, s: &X) -> X {
        self.rhs_with(s, self.heading(s).sin_cos())
    }

    /// Heading `phi = phi_0 + r/(2 b1) (th_r - th_l)` of an integration vector (rad).
    #[inline]
    pub fn heading(&self, s: &X) -> f64 {
        self.phi0 + self.drive.heading(s[2], s[3])
    }

    /// [`rhs`](Self::rhs) given `(sin, cos)` of [`heading`](Self::heading)`(s)`, so that
    /// the integrator can obtain them more cheaply than by one `sin_cos` per stage.
    #[inline]
    pub fn rhs_with(&self, s: &X, (sin, cos): (f64, f64)) -> X {
        let (w_r, w_l, q_r, q_l) = (s[4], s[5], s[6], s[7]);
        // v as the measurement's; omega as the heading's rate (`DiffDrive::heading`).
        let v = self.drive.body_velocity([w_r, w_l]).v;
        let omega = self.drive.heading(w_r, w_l);
        let (v_r, dz_r, sat_r) = self.pi(self.w_ref[0], w_r, s[8]);
        let (v_l, dz_l, sat_l) = self.pi(self.w_ref[1], w_l, s[9]);
        let (i_r, i_l) = if self.drive_off {
            (0.0, 0.0)
        } else {
            (
                (v_r - self.emf * w_r) * self.inv_res + q_r,
                (v_l - self.emf * w_l) * self.inv_res + q_l,
            )
        };
        let t_r = self.torque_per_amp * i_r - self.damping * w_r;
        let t_l = self.torque_per_amp * i_l - self.damping * w_l;
        let (dv, domega) = self.body_accel(v, omega, t_r, t_l);
        // Times 1/r, not over r as `DiffDrive::wheel_speeds` (the inner loop's own rounding).
        let b1 = self.drive.b1();
        let dw_r = (dv + b1 * domega) * self.inv_radius;
        let dw_l = (dv - b1 * domega) * self.inv_radius;
        let (dq_r, dq_l, dz_r, dz_l) = if self.drive_off {
            (0.0, 0.0, 0.0, 0.0)
        } else {
            // q' (non-stiff part) = -i_qs' = -(V' - K_e N_a w')/R
            let dvolt = |sat: bool, dw: f64, dz: f64| {
                if sat {
                    0.0
                } else {
                    -self.kp * dw + self.ki * dz
                }
            };
            (
                -(dvolt(sat_r, dw_r, dz_r) - self.emf * dw_r) * self.inv_res,
                -(dvolt(sat_l, dw_l, dz_l) - self.emf * dw_l) * self.inv_res,
                dz_r,
                dz_l,
            )
        };
        X::from([
            v * cos,
            v * sin,
            w_r,
            w_l,
            dw_r,
            dw_l,
            dq_r,
            dq_l,
            dz_r,
            dz_l,
        ])
    }

    /// A state as an integration vector (currents become deviations `q = i - i_qs`).
    pub fn to_x(&self, s: &UgvState) -> X {
        let qs = self.i_qs(s.w_r, s.w_l, s.z_r, s.z_l);
        X::from([
            s.x,
            s.y,
            s.th_r,
            s.th_l,
            s.w_r,
            s.w_l,
            s.i_r - qs[0],
            s.i_l - qs[1],
            s.z_r,
            s.z_l,
        ])
    }

    /// An integration vector back into a state (`i = i_qs + q`).
    pub fn from_x(&self, x: &X) -> UgvState {
        let qs = self.i_qs(x[4], x[5], x[8], x[9]);
        UgvState {
            x: x[0],
            y: x[1],
            th_r: x[2],
            th_l: x[3],
            w_r: x[4],
            w_l: x[5],
            i_r: x[6] + qs[0],
            i_l: x[7] + qs[1],
            z_r: x[8],
            z_l: x[9],
        }
    }
}

/// A state as a plain vector `[x, y, th_r, th_l, w_r, w_l, i_r, i_l, z_r, z_l]`.
pub fn state_vec(s: &UgvState) -> X {
    X::from([
        s.x, s.y, s.th_r, s.th_l, s.w_r, s.w_l, s.i_r, s.i_l, s.z_r, s.z_l,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_state() -> UgvState {
        UgvState {
            x: 0.1,
            y: -0.2,
            th_r: 3.0,
            th_l: 1.0,
            w_r: 9.0,
            w_l: 4.0,
            i_r: 0.05,
            i_l: -0.02,
            z_r: 0.3,
            z_l: 0.1,
        }
    }

    /// The resolved accelerations satisfy the model's equations (`docs/UGV.md`), with the
    /// drive torque `T = N_a (K_t i - J_motor N_a w' - b_motor N_a w)` evaluated at the
    /// *resulting* `w'` (checks the implicit rotor-inertia coupling), and the current
    /// obeys `L i' = V - K_e N_a w - R i`.
    #[test]
    fn derivatives_satisfy_the_original_equations() {
        let p = UgvParams::ana2();
        let (v_cmd, om_cmd) = (0.2, 1.0);
        let m = Model::new(&p, 0.3, Command::new(v_cmd, om_cmd), false);
        let st = sample_state();
        let x = m.to_x(&st);
        let d = m.rhs(&x);
        let (w_r, w_l, dw_r, dw_l) = (st.w_r, st.w_l, d[4], d[5]);
        let v = p.r * (w_r + w_l) / 2.0;
        let om = p.r * (w_r - w_l) / (2.0 * p.b1);
        let dv = p.r * (dw_r + dw_l) / 2.0;
        let dom = p.r * (dw_r - dw_l) / (2.0 * p.b1);
        let torque = |i: f64, w: f64, dw: f64| {
            p.n_a * (p.k_t * i - p.j_motor * p.n_a * dw - p.b_motor * p.n_a * w)
        };
        let t_r = torque(st.i_r, w_r, dw_r);
        let t_l = torque(st.i_l, w_l, dw_l);
        let mass = p.m_c + 2.0 * p.m_w;
        let inertia = p.i_c + 2.0 * p.m_w * p.b1 * p.b1 + 2.0 * p.i_m;
        let d_cg = -p.b2;
        let r1 =
            (mass + 2.0 * p.i_w / (p.r * p.r)) * dv - p.m_c * d_cg * om * om - (t_r + t_l) / p.r;
        let r2 = (inertia + 2.0 * p.i_w * p.b1 * p.b1 / (p.r * p.r)) * dom + p.m_c * d_cg * om * v
            - p.b1 * (t_r - t_l) / p.r;
        let scale = (t_r.abs() + t_l.abs()) / p.r;
        assert!(
            r1.abs() < 1e-12 * scale.max(1.0),
            "v equation residual {r1}"
        );
        assert!(
            r2.abs() < 1e-12 * scale.max(1.0),
            "omega equation residual {r2}"
        );
        // and the rotor term is not negligible here (the test would notice dropping it)
        let rotor = 2.0 * p.j_motor * p.n_a * p.n_a / (p.r * p.r) * dv;
        assert!(rotor.abs() > 1e3 * r1.abs().max(1e-15));
        // kinematics
        let phi = 0.3 + p.r / (2.0 * p.b1) * (st.th_r - st.th_l);
        assert!((d[0] - v * phi.cos()).abs() < 1e-15 && (d[1] - v * phi.sin()).abs() < 1e-15);
        assert_eq!((d[2], d[3]), (w_r, w_l));
        // PI and motor: i' = q' + i_qs' must equal (V - K_e N_a w - R i)/L
        let e_r = (v_cmd + p.b1 * om_cmd) / p.r - w_r;
        assert_eq!(d[8], e_r);
        let volt = p.kp * e_r + p.ki * st.z_r;
        let di_expected = (volt - p.k_e * p.n_a * w_r - p.r_motor * st.i_r) / p.l_motor;
        let dvolt = -p.kp * dw_r + p.ki * e_r;
        let di_qs = (dvolt - p.k_e * p.n_a * dw_r) / p.r_motor;
        let di = m.lambda * x[I_R] + d[I_R] + di_qs;
        assert!(
            (di - di_expected).abs() < 1e-9 * di_expected.abs(),
            "{di} vs {di_expected}"
        );
    }

    #[test]
    fn saturation_and_anti_windup() {
        let p = UgvParams::ana2();
        let m = Model::new(&p, 0.0, Command::new(10.0, 0.0), false);
        // huge error, integrator already large: output clamps and integration stops
        let st = UgvState {
            z_r: 100.0,
            z_l: -100.0,
            ..Default::default()
        };
        let x = m.to_x(&st);
        assert_eq!(x[I_R], -p.v_supply / p.r_motor);
        let d = m.rhs(&x);
        assert_eq!(d[8], 0.0);
        // left integrator is deep negative with positive error: output clamped at -V,
        // integration continues (it unwinds)
        assert_eq!(x[I_L], p.v_supply / p.r_motor);
        assert!(d[9] > 0.0);
        // saturated: V' = 0, so i_qs' = -K_e N_a w'/R
        assert!((d[I_R] - p.k_e * p.n_a * d[4] / p.r_motor).abs() < 1e-12);
    }

    #[test]
    fn conversions_round_trip() {
        let p = UgvParams::ana2();
        let s = sample_state();
        for off in [false, true] {
            let m = Model::new(&p, 0.0, Command::new(0.3, -0.5), off);
            let back = m.from_x(&m.to_x(&s));
            assert!((state_vec(&back) - state_vec(&s)).amax() < 1e-15);
        }
    }
}
