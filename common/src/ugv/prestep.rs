//! Prestepping: a copy of the robot integrated ahead, while the plant is idle, to a future
//! instant (the next sampling tick), valid while nothing changes the held command, so that
//! reaching the instant costs a swap instead of the integration. Used by the simulated
//! robot ([`crate::plant_core::SimulatedUgv`]) for the session's idle work
//! ([`crate::plant_core::PlantSession::handle_idle`]).

use super::Ugv;

/// A copy of the robot integrated ahead to one instant (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct Prestep {
    /// The copy (its allocation is kept between uses).
    spare: Option<Box<Ugv>>,
    /// The instant the copy was integrated to; valid only with `valid`.
    at: f64,
    valid: bool,
    adopted: u64,
}

impl Prestep {
    /// Integrate a copy of `ugv`, which is at time `from`, to `to` (nothing if `to <= from`
    /// or the copy is already there).
    pub fn prepare(&mut self, ugv: &Ugv, from: f64, to: f64) {
        if to <= from || to.is_nan() || (self.valid && self.at == to) {
            return;
        }
        let spare = self.spare.get_or_insert_with(|| Box::new(ugv.clone()));
        (**spare).clone_from(ugv);
        spare.step(to - from);
        self.at = to;
        self.valid = true;
    }

    /// How many prepared copies were adopted.
    pub fn adopted(&self) -> u64 {
        self.adopted
    }

    /// The held command (or anything else of the robot's) changed: drop the copy.
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    /// If the copy is for an instant in `(from, now]`, swap it into `ugv` and return that
    /// instant (the caller's clock moves there). Integrating the robot to an instant before
    /// the copy's, without a change, keeps the copy valid: its trajectory is the same.
    pub fn adopt(&mut self, ugv: &mut Ugv, from: f64, now: f64) -> Option<f64> {
        if !self.valid || self.at <= from || self.at > now {
            return None;
        }
        let spare = self.spare.as_mut()?;
        std::mem::swap(ugv, spare);
        self.valid = false;
        self.adopted += 1;
        Some(self.at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ugv::UgvParams;
    use proto::geom::{Command, Pose};

    fn moving() -> Ugv {
        let mut u = Ugv::new(UgvParams::ana2(), Pose::default());
        u.set_command(Command { v: 0.3, omega: 0.2 });
        u.step(0.05);
        u
    }

    #[test]
    fn adopting_equals_integrating_in_one_go() {
        let mut direct = moving();
        let mut via = moving();
        let mut pre = Prestep::default();
        pre.prepare(&via, 0.05, 0.06);
        assert_eq!(pre.adopt(&mut via, 0.05, 0.059), None, "not there yet");
        assert_eq!(pre.adopt(&mut via, 0.05, 0.061), Some(0.06));
        direct.step(0.06 - 0.05);
        assert_eq!(direct.state, via.state);
        assert_eq!(pre.adopt(&mut via, 0.06, 0.07), None, "used once");
    }

    #[test]
    fn an_invalidated_copy_is_not_adopted() {
        let mut u = moving();
        let mut pre = Prestep::default();
        pre.prepare(&u, 0.05, 0.06);
        pre.invalidate();
        let before = u.state;
        assert_eq!(pre.adopt(&mut u, 0.05, 0.06), None);
        assert_eq!(u.state, before);
        pre.prepare(&u, 0.06, 0.06);
        assert_eq!(
            pre.adopt(&mut u, 0.05, 0.06),
            None,
            "an empty interval prepares nothing"
        );
    }
}
