//! Look-ahead Gain Scheduler ("Beyond the dissertation", its future work): the GS of
//! Chapter V (`docs/GSM.md`) schedules on the tracker's commanded curvature only, so it
//! notices a tighter turn only once the robot is in it. This variant also looks along the
//! path over the stretch the robot can cover before its next command can act (from the
//! predicted pose's closest path point, one delayed period `K tau_hat` plus the tracker's
//! reference distance) and schedules on the tightest curvature there:
//! `K_new(max(|kappa_cmd|, max |kappa_path|), tau_hat)`, keeping the tracker's own
//! curvature for the turn rate.

use super::Gsm;
use crate::path::Path;
use crate::tracker::TrackerOutput;
use proto::geom::{Command, Pose};

/// Path curvature is sampled this often along the look-ahead window (m).
pub const SAMPLE_STEP: f64 = 0.01;

impl Gsm {
    /// Tightest `|curvature|` of `path` over `[from, to]` (arc length, m).
    pub fn max_path_curvature(path: &Path, from: f64, to: f64) -> f64 {
        let (from, to) = (from.max(0.0), to.min(path.length()));
        if !(from.is_finite() && to.is_finite()) || to <= from {
            return path.curvature(from).abs();
        }
        let n = ((to - from) / SAMPLE_STEP).ceil().clamp(1.0, 10_000.0) as usize;
        (0..=n)
            .map(|i| {
                path.curvature(from + (to - from) * i as f64 / n as f64)
                    .abs()
            })
            .fold(0.0, f64::max)
    }

    /// GS stage with look-ahead along `path` when `config.look_ahead` is on (otherwise
    /// exactly [`Gsm::schedule`]). `predicted` is the pose the tracker ran on.
    pub fn schedule_on_path(&self, out: &TrackerOutput, path: &Path, predicted: Pose) -> Command {
        let base = self.schedule(out);
        if !(self.config.look_ahead && self.config.use_gs && out.curvature.is_finite()) {
            return base;
        }
        let tau = self.tau_hat();
        let from = path.nearest(predicted.x, predicted.y).d;
        let to = out.reference_d.max(from) + out.cmd.v.abs() * tau;
        let kappa_ahead = Self::max_path_curvature(path, from, to);
        if kappa_ahead <= out.curvature.abs() {
            return base;
        }
        let k_new = self.gain_schedule().k_new(kappa_ahead, tau);
        let speed = base.v.signum() * base.v.abs().min(k_new);
        let cmd = Command::new(speed, speed * out.curvature);
        if cmd.is_finite() {
            cmd
        } else {
            Command::STOP
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gsm::{Gsm, GsmConfig};

    /// On the `ispace` path (0.6 m straight along +x, then an arc of curvature 1.5): near
    /// the end of the straight the arc is within reach and the look-ahead must slow down
    /// (strictly); at the start, or when the tracker already commands the arc's curvature,
    /// it must not act. (`turn90` is a polyline whose corner has no curvature: a look-ahead
    /// test on it passed with the look-ahead doing nothing.)
    #[test]
    fn slows_down_before_a_tight_turn_and_not_on_a_straight() {
        let path = Path::builtin("ispace").unwrap();
        let mut cfg = GsmConfig::preset("gsm").unwrap();
        cfg.look_ahead = true;
        let mut g = Gsm::new(cfg.clone());
        g.handle_rtt(0.3);
        let out = TrackerOutput {
            cmd: Command::new(0.45, 0.0),
            curvature: 0.0,
            reference: path.point(0.58),
            reference_d: 0.58,
        };
        let near_turn = Pose::new(0.55, 0.0, 0.0);
        // The window [0.55, 0.58 + v tau_hat] reaches into the arc.
        let reach = 0.58 + out.cmd.v * g.tau_hat();
        assert!(reach > 0.6, "window ends at {reach}");
        let kappa = Gsm::max_path_curvature(&path, 0.55, reach);
        assert!((kappa - 1.5).abs() < 1e-9, "curvature ahead {kappa}");
        let plain = g.schedule(&out);
        let ahead = g.schedule_on_path(&out, &path, near_turn);
        assert!(ahead.v < plain.v, "ahead {ahead:?} plain {plain:?}");
        assert!(ahead.v > 0.0 && ahead.omega == 0.0, "{ahead:?}");
        // Far from the arc on the straight, nothing changes.
        let far = TrackerOutput {
            reference_d: 0.1,
            reference: path.point(0.1),
            ..out
        };
        let early = g.schedule_on_path(&far, &path, Pose::new(0.0, 0.0, 0.0));
        assert_eq!(early, g.schedule(&far));
        // Already commanding the tightest curvature ahead (equal, not tighter): no change.
        let turning = TrackerOutput {
            curvature: kappa,
            cmd: Command::new(0.45, 0.45 * kappa),
            ..out
        };
        assert_eq!(
            g.schedule_on_path(&turning, &path, near_turn),
            g.schedule(&turning)
        );
        // Off: identical to the plain GS.
        cfg.look_ahead = false;
        let mut off = Gsm::new(cfg);
        off.handle_rtt(0.3);
        assert_eq!(
            off.schedule_on_path(&out, &path, near_turn),
            off.schedule(&out)
        );
    }
}
