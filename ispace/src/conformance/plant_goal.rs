//! The `goal` case of `ispace conformance plant --to-goal` (docs/PROTOCOL.md §14, the
//! plant's own goal check): the tester drives the robot through the goal with commands
//! that never carry `FLAG_DONE`, and the plant must end the run there by itself.
//!
//! The robot is steered onto a line parallel to the path's end tangent, half the goal
//! radius to its side, and along it through the goal: it passes within the radius of the
//! end point, but never nearer than half of it, and never crosses the finish line within
//! less than half the radius of the end point. So a plant that tests the goal with the
//! shared radius ends the run, and one that tests it with a smaller radius (a wrong goal
//! test) keeps sampling from poses at the goal.

use super::link::ms;
use super::plant::{Controller, DONE_SILENCE, SAMPLE_WAIT};
use common::path::Path;
use proto::geom::{wrap_angle, Command};
use std::time::{Duration, Instant};

/// How far to the side of the end point the line runs, as a fraction of the radius.
const OFFSET: f64 = 0.5;
/// Where on the line the robot joins it: this far before the end point (m).
const JOIN: f64 = 0.4;
/// The pure-pursuit lookahead along the line (m).
const LOOKAHEAD: f64 = 0.1;
/// Within this of the joining point, the robot follows the line (m).
const JOINED: f64 = 0.03;
/// Cruise speed (m/s) and the turn rate's gain (1/s) and bound (rad/s).
const SPEED: f64 = 0.2;
const GAIN: f64 = 2.0;
const MAX_TURN: f64 = 1.0;
/// Heading errors above this are turned away in place first (rad).
const TURN_IN_PLACE: f64 = 0.3;
/// The longest drive to the goal.
const DRIVE: Duration = Duration::from_secs(60);

/// The command that heads from `pose` to `(tx, ty)`.
fn towards(x: f64, y: f64, phi: f64, tx: f64, ty: f64) -> Command {
    let err = wrap_angle((ty - y).atan2(tx - x) - phi);
    let omega = (GAIN * err).clamp(-MAX_TURN, MAX_TURN);
    if err.abs() > TURN_IN_PLACE {
        Command::new(0.0, omega)
    } else {
        Command::new(SPEED * err.cos(), omega)
    }
}

/// §14: driven through the goal without `FLAG_DONE`, the plant sends at most one sample
/// from a pose at the goal and then no more (silent for [`DONE_SILENCE`]), its last
/// sample near the goal.
pub(super) fn goal(c: &mut Controller, path: &Path, radius: f64) -> Result<String, String> {
    let e = path.end();
    let h = path.end_heading();
    let (t, n) = ([h.cos(), h.sin()], [-h.sin(), h.cos()]);
    // The point of the line `along` metres past the end point.
    let line = |along: f64| {
        [
            e[0] + along * t[0] + OFFSET * radius * n[0],
            e[1] + along * t[1] + OFFSET * radius * n[1],
        ]
    };
    let join = line(-JOIN);
    let (mut joined, mut at_goal) = (false, None);
    let start = Instant::now();
    let mut last = *c.log.last().ok_or("no sample")?;
    loop {
        let wait = if at_goal.is_some() {
            DONE_SILENCE
        } else {
            SAMPLE_WAIT
        };
        let q = match c.sample(wait) {
            Ok(q) => q,
            Err(e) if !e.starts_with("no sample within") => return Err(e),
            Err(_) => {
                let p = last.p.pose;
                let d = (p.x - e[0]).hypot(p.y - e[1]);
                return if d <= 2.0 * radius {
                    Ok(format!(
                        "no FLAG_DONE sent: the last sample, {}, {d:.3} m from the goal; then \
                         silent for {}",
                        last.p.sample_seq,
                        ms(wait)
                    ))
                } else {
                    Err(format!(
                        "stopped sampling {d:.3} m from the goal (sample {}), not at it",
                        last.p.sample_seq
                    ))
                };
            }
        };
        let p = q.p.pose;
        if let Some((seq, d)) = at_goal {
            return Err(format!(
                "sample {seq} from a pose at the goal ({d:.3} m from its end point, radius \
                 {radius} m), and sample {} after it: no end of run at the goal",
                q.p.sample_seq
            ));
        }
        if path.at_goal(p.x, p.y, radius) {
            at_goal = Some((q.p.sample_seq, (p.x - e[0]).hypot(p.y - e[1])));
        }
        let along = (p.x - e[0]) * t[0] + (p.y - e[1]) * t[1];
        if along > JOIN || start.elapsed() > DRIVE {
            return Err(format!(
                "driven {along:.3} m past the goal's end point in {} without a sample at the \
                 goal",
                ms(start.elapsed())
            ));
        }
        joined |= (p.x - join[0]).hypot(p.y - join[1]) < JOINED;
        let target = if joined {
            line(along + LOOKAHEAD)
        } else {
            join
        };
        let cmd = towards(p.x, p.y, p.phi, target[0], target[1]);
        let x = c.answer(&q, cmd, 0);
        c.send(&x);
        last = q;
    }
}
