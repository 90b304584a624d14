//! Trajectory tracking of a timed reference (Kanayama, Kimura, Miyazaki and Noguchi, "A
//! stable tracking control method for an autonomous mobile robot", ICRA 1990): the
//! reference pose `p_r` and its feed-forward `(v_r, omega_r)` at one instant, the error
//! `e = R(-phi) (p_r - p)` in the robot frame (`e_x` ahead, `e_y` to the left,
//! `e_phi = wrap(phi_r - phi)`), and
//! `v = v_r cos e_phi + k_x e_x`, `omega = omega_r + v_r (k_y e_y + k_phi sin e_phi)`,
//! the position errors saturated at [`KanayamaGains::max_error`].
//!
//! The plant runs it at its own period on a plan of the `stream` middleware
//! ([`proto::wire::Plan`], [`PlanTracker`]); the middleware runs the same law on its
//! model to predict the robot under the plan in flight.

use super::robot_frame_error;
use proto::geom::{wrap_angle, Command, Pose};
use proto::wire::Plan;

/// The law's gains. [`KANAYAMA_GAINS`] is the one set the project uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KanayamaGains {
    /// Along-track gain (1/s).
    pub k_x: f64,
    /// Cross-track gain (1/m^2).
    pub k_y: f64,
    /// Heading gain (1/m); `2 sqrt(k_y)` damps the cross-track error critically.
    pub k_phi: f64,
    /// The position errors are saturated at this (m) before the gains: a plan far from
    /// the robot (one that started before the robot could follow it) is joined at a
    /// bounded extra speed, never at the gains' full pull.
    pub max_error: f64,
}

/// The gains of the plant's local tracking (docs/ARENA.md, `stream`): the along-track
/// error closes in about 0.2 s, the cross-track one with a natural frequency of
/// `sqrt(k_y) v_r` (2.7 rad/s at 0.45 m/s), critically damped; slow enough for the
/// wheels' speed loops (docs/UGV.md) to follow.
pub const KANAYAMA_GAINS: KanayamaGains = KanayamaGains {
    k_x: 5.0,
    k_y: 36.0,
    k_phi: 12.0,
    max_error: 0.03,
};

/// The command that tracks `reference` (pose, feed-forward) from `pose`; STOP for
/// non-finite input.
pub fn kanayama(g: &KanayamaGains, pose: Pose, reference: Pose, ff: Command) -> Command {
    let (e_x, e_y) = robot_frame_error(pose, [reference.x, reference.y]);
    let (e_x, e_y) = (
        e_x.clamp(-g.max_error, g.max_error),
        e_y.clamp(-g.max_error, g.max_error),
    );
    let e_phi = wrap_angle(reference.phi - pose.phi);
    let cmd = Command::new(
        ff.v * e_phi.cos() + g.k_x * e_x,
        ff.omega + ff.v * (g.k_y * e_y + g.k_phi * e_phi.sin()),
    );
    if cmd.is_finite() {
        cmd
    } else {
        Command::STOP
    }
}

/// A plan anchored on a clock: point times are `anchor` + the plan's offsets (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanTracker {
    /// The instant of the sample the plan answers (plant clock, s).
    pub anchor: f64,
    pub plan: Plan,
}

impl PlanTracker {
    /// The command at `t` from `pose` ([`kanayama`] on the plan's point at `t`), or `None`
    /// past the plan's last point.
    pub fn command(&self, t: f64, pose: Pose) -> Option<Command> {
        let (reference, ff) = self.plan.at(t - self.anchor)?;
        Some(kanayama(&KANAYAMA_GAINS, pose, reference, ff))
    }

    /// The instant of the plan's last point (s).
    pub fn end(&self) -> f64 {
        self.anchor + self.plan.end_s()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_the_reference_the_law_is_the_feed_forward() {
        let p = Pose::new(1.0, 2.0, 0.7);
        let ff = Command::new(0.4, 0.3);
        let c = kanayama(&KANAYAMA_GAINS, p, p, ff);
        assert!((c.v - 0.4).abs() < 1e-12 && (c.omega - 0.3).abs() < 1e-12);
    }

    #[test]
    fn the_law_closes_each_error() {
        let ff = Command::new(0.4, 0.0);
        let g = &KANAYAMA_GAINS;
        let at = Pose::default();
        // Reference ahead: faster. To the left: turn left. Heading left: turn left.
        assert!(kanayama(g, at, Pose::new(0.1, 0.0, 0.0), ff).v > 0.4);
        assert!(kanayama(g, at, Pose::new(-0.1, 0.0, 0.0), ff).v < 0.4);
        assert!(kanayama(g, at, Pose::new(0.0, 0.05, 0.0), ff).omega > 0.0);
        assert!(kanayama(g, at, Pose::new(0.0, 0.0, 0.2), ff).omega > 0.0);
        assert_eq!(
            kanayama(g, Pose::new(f64::NAN, 0.0, 0.0), at, ff),
            Command::STOP
        );
    }

    #[test]
    fn a_far_reference_is_joined_at_a_bounded_pull() {
        let g = &KANAYAMA_GAINS;
        let ff = Command::new(0.4, 0.0);
        let far = kanayama(g, Pose::default(), Pose::new(2.0, 1.0, 0.0), ff);
        let near = kanayama(g, Pose::default(), Pose::new(0.03, 0.03, 0.0), ff);
        assert_eq!(far, near);
        assert!((far.v - (0.4 + g.k_x * g.max_error)).abs() < 1e-12);
    }
}
