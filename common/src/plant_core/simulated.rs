//! The simulated robot behind a plant session: the UGV model of docs/UGV.md ([`Ugv`], Ana2
//! by default), integrated in the session's time, prestepped to the next tick while the
//! session is idle ([`Prestep`]), and seen through the iSpace camera ([`CameraNoise`],
//! docs/UGV.md "Camera noise") when its samples are measured. Also the convenience
//! constructor [`PlantCore::new`] that puts it behind a session.

use super::{PlantConfig, PlantCore, PlantSession, Robot};
use crate::geom::{Command, Pose};
use crate::path::Path;
use crate::ugv::{CameraNoise, Prestep, Ugv, UgvParams};

/// A simulated UGV: its time is the session's to drive (see [`Robot`]).
#[derive(Debug, Clone)]
pub struct SimulatedUgv {
    ugv: Ugv,
    /// The instant `ugv` was integrated to (s).
    t: f64,
    prestep: Prestep,
    /// The camera's measurement noise; `None`: samples carry the true pose.
    camera: Option<CameraNoise>,
}

impl SimulatedUgv {
    /// A robot with `params` at rest at `pose` at time 0, measured through `camera`.
    pub fn new(params: UgvParams, pose: Pose, camera: Option<CameraNoise>) -> Self {
        Self {
            ugv: Ugv::new(params, pose),
            t: 0.0,
            prestep: Prestep::default(),
            camera,
        }
    }

    /// The model (state, parameters, held command).
    pub fn ugv(&self) -> &Ugv {
        &self.ugv
    }

    /// How many ticks adopted a prestepped copy instead of integrating.
    pub fn prestepped(&self) -> u64 {
        self.prestep.adopted()
    }
}

impl Robot for SimulatedUgv {
    fn advance_to(&mut self, now: f64) {
        if let Some(at) = self.prestep.adopt(&mut self.ugv, self.t, now) {
            self.t = at;
        }
        if now > self.t {
            self.ugv.step(now - self.t);
            self.t = now;
        }
    }

    fn pose(&self) -> Pose {
        self.ugv.pose()
    }

    fn measure(&mut self) -> Pose {
        let truth = self.ugv.pose();
        match self.camera.as_mut() {
            Some(n) => n.measure(truth),
            None => truth,
        }
    }

    fn body_velocity(&self) -> Command {
        self.ugv.body_velocity()
    }

    fn wheel_speeds(&self) -> [f64; 2] {
        self.ugv.wheel_speeds()
    }

    fn command(&self) -> Command {
        self.ugv.command()
    }

    fn set_command(&mut self, _now: f64, cmd: Command) {
        self.prestep.invalidate();
        self.ugv.set_command(cmd);
    }

    fn coast_to(&mut self, t: f64) -> bool {
        self.advance_to(t);
        true
    }

    /// Integrate a copy to `next_tick`, which that tick then adopts instead of integrating
    /// (the same trajectory; a command set first discards the copy).
    fn handle_idle(&mut self, next_tick: f64) {
        self.prestep.prepare(&self.ugv, self.t, next_tick);
    }
}

impl PlantCore {
    /// A session of the simulated UGV with `params`, at rest at the start of `path` at
    /// time 0, measured through the iSpace camera when `cfg.noise_seed` is set.
    pub fn new(cfg: PlantConfig, params: UgvParams, path: Path) -> Self {
        let camera = cfg.noise_seed.map(CameraNoise::ispace);
        let robot = SimulatedUgv::new(params, path.start_pose(), camera);
        PlantSession::with_robot(cfg, robot, path)
    }
}
