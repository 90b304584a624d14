//! The simulated robot behind a plant session: the UGV model of docs/UGV.md ([`Ugv`], Ana2
//! by default), integrated in the session's time, prestepped to the next tick while the
//! session is idle ([`Prestep`]), and seen through the iSpace camera ([`CameraNoise`],
//! docs/UGV.md "Camera noise") when its samples are measured. Also the convenience
//! constructor [`PlantCore::new`] that puts it behind a session.

use super::{PlantConfig, PlantCore, PlantSession, Robot};
use crate::path::Path;
use crate::ugv::{CameraNoise, DiffDrive, OdometryDrift, Prestep, Ugv, UgvParams};
use proto::geom::{Command, Pose};

/// A simulated UGV: its time is the session's to drive (see [`Robot`]).
#[derive(Debug, Clone)]
pub struct SimulatedUgv {
    ugv: Ugv,
    /// The instant `ugv` was integrated to (s).
    t: f64,
    prestep: Prestep,
    /// The camera's measurement noise; `None`: samples carry the true pose.
    camera: Option<CameraNoise>,
    /// The encoders' error (with the camera's noise); `None`: perfect odometry.
    drift: Option<OdometryDrift>,
}

impl SimulatedUgv {
    /// A robot with `params` at rest at `pose` at time 0, measured through `camera`.
    pub fn new(params: UgvParams, pose: Pose, camera: Option<CameraNoise>) -> Self {
        Self {
            ugv: Ugv::new(params, pose),
            t: 0.0,
            prestep: Prestep::default(),
            camera,
            drift: None,
        }
    }

    /// The same robot whose odometry drifts by `drift`.
    pub fn with_drift(mut self, drift: OdometryDrift) -> Self {
        self.drift = Some(drift);
        self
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
        if let Some(d) = self.drift.as_mut() {
            let (s, p) = (&self.ugv.state, &self.ugv.params);
            d.handle_wheels(s.th_r, s.th_l, self.ugv.pose().phi, DiffDrive::of(p));
        }
    }

    fn odometry(&self) -> Pose {
        let truth = self.ugv.pose();
        match &self.drift {
            Some(d) => {
                let e = d.error();
                Pose::new(truth.x + e.x, truth.y + e.y, truth.phi + e.phi)
            }
            None => truth,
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
        let mut robot = SimulatedUgv::new(params, path.start_pose(), camera);
        if let Some(seed) = cfg.noise_seed {
            robot = robot.with_drift(OdometryDrift::encoders(seed));
        }
        PlantSession::with_robot(cfg, robot, path)
    }
}
