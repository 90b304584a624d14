//! Differential-drive kinematics, the one copy: a robot whose two wheels of radius `r`
//! sit `b1` either side of its centre (half the track), as the dissertation's Chapter III
//! names them (and [`UgvParams::r`], [`UgvParams::b1`], the robot file's keys). Every
//! place that turns wheel speeds into a body velocity or back (the simulated robot, its
//! dynamics, the controller's measured velocity, the model-based FP, the ROS 2 robot)
//! calls these, so they agree to the bit.

use super::UgvParams;
use proto::geom::Command;

/// The kinematics of one differential-drive robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrive {
    r: f64,
    b1: f64,
    /// `r/(2 b1)`: heading per unit of wheel-angle difference.
    c: f64,
}

impl DiffDrive {
    /// Wheel radius `r` and half track `b1` (m).
    pub fn new(r: f64, b1: f64) -> Self {
        Self {
            r,
            b1,
            c: r / (2.0 * b1),
        }
    }

    /// The kinematics of robot `p`.
    pub fn of(p: &UgvParams) -> Self {
        Self::new(p.r, p.b1)
    }

    /// Wheel radius `r` (m).
    pub fn r(&self) -> f64 {
        self.r
    }

    /// Half the track `b1` (m): the distance from the centre to each wheel.
    pub fn b1(&self) -> f64 {
        self.b1
    }

    /// Body velocity of the wheel speeds `[w_r, w_l]` (rad/s):
    /// `v = r (w_r + w_l)/2`, `omega = r (w_r - w_l)/(2 b1)`.
    #[inline]
    pub fn body_velocity(&self, [w_r, w_l]: [f64; 2]) -> Command {
        Command {
            v: self.r * (w_r + w_l) / 2.0,
            omega: self.r * (w_r - w_l) / (2.0 * self.b1),
        }
    }

    /// Wheel speeds `[w_r, w_l]` (rad/s) of a body velocity: `(v ± b1 omega)/r`.
    #[inline]
    pub fn wheel_speeds(&self, cmd: Command) -> [f64; 2] {
        [
            (cmd.v + self.b1 * cmd.omega) / self.r,
            (cmd.v - self.b1 * cmd.omega) / self.r,
        ]
    }

    /// Heading `r/(2 b1) (a_r - a_l)` of the wheel angles `a_r`, `a_l` (rad) from where
    /// both were 0; of wheel speeds, the heading rate (rad/s). The dynamics integrate the
    /// heading in this form, which rounds differently from [`Self::body_velocity`]'s
    /// `omega`: each keeps its own.
    #[inline]
    pub fn heading(&self, a_r: f64, a_l: f64) -> f64 {
        self.c * (a_r - a_l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wheel_speeds_and_body_velocity_are_inverse() {
        let k = DiffDrive::of(&UgvParams::ana2());
        let cmd = Command::new(0.2, 1.3);
        let back = k.body_velocity(k.wheel_speeds(cmd));
        assert!((back.v - cmd.v).abs() < 1e-15 && (back.omega - cmd.omega).abs() < 1e-14);
        // Turning on the spot: the wheels turn opposite ways, b1 omega / r each.
        let [w_r, w_l] = k.wheel_speeds(Command::new(0.0, 1.0));
        assert_eq!(w_r, -w_l);
        assert_eq!(w_r, 0.0865 / UgvParams::ana2().r);
        // A full turn of the right wheel alone turns the robot by r/(2 b1) of it.
        let p = UgvParams::ana2();
        assert_eq!(k.heading(1.0, 0.0), p.r / (2.0 * p.b1));
    }
}
