//! Commands in flight, for the predictors of the periodic loop.
//!
//! In the periodic loop (docs/PROTOCOL.md, "The loop") the plant samples every period and
//! the controller answers every sample, so when a sample arrives the commands answering
//! the samples after the one the robot applies are still on their way. A predictor that
//! runs the robot model over the delay must run it through each of them from its landing
//! ([`predict_through`]), as a Smith predictor replays its command history. In the
//! stop-and-wait loop no command is in flight at a sample but the one the robot holds.
//!
//! [`InFlight`] remembers the commands sent (by the sample they answer) and hands back the
//! ones after the applied sample; [`predict_through`] (`crate::gsm::predict`, beside the
//! prediction it generalises) is the model over a schedule.

use proto::geom::Command;
use std::collections::VecDeque;

/// Commands remembered: 10 s of samples at 10 ms, more than any round trip a plant waits.
pub const KEPT: usize = 1024;

/// One command sent: the sample it answers (its number and instant on the plant's clock)
/// and the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sent {
    pub seq: u64,
    pub t: f64,
    pub cmd: Command,
}

/// The commands sent, oldest first, at most [`KEPT`].
#[derive(Debug, Clone, Default)]
pub struct InFlight {
    sent: VecDeque<Sent>,
}

impl InFlight {
    pub fn new() -> Self {
        Self::default()
    }

    /// The command answering sample `seq` taken at `t` was sent.
    pub fn handle_sent(&mut self, seq: u64, t: f64, cmd: Command) {
        if self.sent.len() == KEPT {
            self.sent.pop_front();
        }
        self.sent.push_back(Sent { seq, t, cmd });
    }

    /// The robot applies the command answering `applied_seq`: forget it and every older
    /// one, and return those still in flight (answering later samples), oldest first.
    pub fn after(&mut self, applied_seq: u64) -> impl Iterator<Item = &Sent> + '_ {
        while self.sent.front().is_some_and(|s| s.seq <= applied_seq) {
            self.sent.pop_front();
        }
        self.sent.iter()
    }

    pub fn len(&self) -> usize {
        self.sent.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sent.is_empty()
    }
}

pub use crate::gsm::predict::predict_through;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gsm::predict::model_predict;
    use crate::ugv::{Ugv, UgvParams};
    use proto::geom::Pose;

    #[test]
    fn without_commands_in_flight_it_is_the_model_prediction() {
        let p = UgvParams::ana2();
        let (pose, vel, cmd) = (
            Pose::new(0.1, 0.2, 0.3),
            Command::new(0.2, 0.1),
            Command::new(0.3, 0.4),
        );
        let a = predict_through(&p, pose, vel, cmd, [], 0.25);
        assert_eq!(a, model_predict(&p, pose, vel, cmd, 0.25));
    }

    #[test]
    fn commands_in_flight_take_over_at_their_landing() {
        // The true robot: settled at rest, then 0.3 m/s from 0.1 s, a turn from 0.2 s.
        let p = UgvParams::ana2();
        let mut ugv = Ugv::new(p.clone(), Pose::default());
        ugv.step(0.1);
        ugv.set_command(Command::new(0.3, 0.0));
        ugv.step(0.1);
        ugv.set_command(Command::new(0.3, 1.0));
        ugv.step(0.2);
        let truth = ugv.pose();
        let schedule = [(0.1, Command::new(0.3, 0.0)), (0.2, Command::new(0.3, 1.0))];
        let through = predict_through(
            &p,
            Pose::default(),
            Command::STOP,
            Command::STOP,
            schedule,
            0.4,
        );
        let e = (through.x - truth.x).hypot(through.y - truth.y);
        assert!(e < 1e-9, "{through:?} {truth:?}");
        // Ignoring them (the stop-and-wait predictor) is far off.
        let held = model_predict(&p, Pose::default(), Command::STOP, Command::STOP, 0.4);
        assert!((held.x - truth.x).hypot(held.y - truth.y) > 0.02);
    }

    #[test]
    fn history_forgets_what_landed_and_stays_bounded() {
        let mut h = InFlight::new();
        for k in 1..=KEPT as u64 + 10 {
            h.handle_sent(k, k as f64 * 0.01, Command::STOP);
        }
        assert_eq!(h.len(), KEPT);
        let left: Vec<u64> = h.after(KEPT as u64).map(|s| s.seq).collect();
        assert_eq!(
            left,
            (KEPT as u64 + 1..=KEPT as u64 + 10).collect::<Vec<_>>()
        );
        assert_eq!(h.after(u64::MAX).count(), 0);
    }
}
