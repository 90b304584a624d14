//! The robot behind a plant session ([`super::PlantSession`]): what the session reads from
//! it and what it tells it, and nothing about how the robot moves.
//!
//! The session owns the protocol (ticks, samples, resends, the watchdog, costs, rows); a
//! [`Robot`] owns motion and measurement. Two kinds fit the one trait:
//!
//! * a robot whose time is the caller's to drive, as the simulated UGV of docs/UGV.md
//!   ([`super::SimulatedUgv`]): [`Robot::advance_to`] integrates it, so it can also be
//!   integrated ahead while idle ([`Robot::handle_idle`]) and coasted to rest after the run
//!   ([`Robot::coast_to`]);
//! * a robot outside the process (say a ROS 2 robot reached over DDS, reporting odometry
//!   pose and twist and taking a twist): its time is its own. `advance_to` only takes in
//!   its latest report (without blocking), `set_command` publishes, `coast_to` is refused
//!   (it coasts in real time, after the session has ended), and its report may be older
//!   than `now` ([`Robot::reading_time`]). Such a robot may have no ground truth: its
//!   [`Robot::pose`] is then its own estimate, and the session's rows and costs are of
//!   that estimate.
//!
//! Such a robot is one more implementation of this trait; the session does not change.

use proto::geom::{Command, Pose};

/// The robot a plant session drives. Times are seconds on the session's clock (the `now`
/// of its `handle_*` calls, non-decreasing).
///
/// Per event the session calls [`Robot::advance_to`] first, then reads the robot and may
/// [`Robot::set_command`] at that instant.
pub trait Robot {
    /// Bring the robot up to `now` under the held command: integrate a model to `now`, or
    /// take in the latest report of a robot outside the process. An instant at or before
    /// the last one changes nothing.
    fn advance_to(&mut self, now: f64);

    /// Where the robot is, as well as it is known: the ground truth of a simulation or of
    /// an external tracker, otherwise the robot's own estimate (odometry). The session's
    /// trajectory rows, costs and goal test use it.
    fn pose(&self) -> Pose;

    /// The pose a sample reports to the controller, taken now (once per sample): a
    /// camera's noisy view of the robot, or its odometry. By default [`Robot::pose`].
    fn measure(&mut self) -> Pose {
        self.pose()
    }

    /// The robot's own estimate of its pose from its wheels, as a controller on board
    /// knows it (a plan is tracked on it, docs/PROTOCOL.md §19.3): integrated wheel
    /// encoders, or a robot's published odometry. By default [`Robot::pose`] (a robot
    /// whose pose is its odometry, or a simulation with perfect encoders).
    fn odometry(&self) -> Pose {
        self.pose()
    }

    /// The instant the current reading describes, if older than the last
    /// [`Robot::advance_to`] (a report that took time to arrive; non-decreasing). Samples
    /// are dated by it, so the RTT the plant measures runs from the pose's instant to the
    /// command's arrival (docs/PROTOCOL.md, "Timestamps"). `None` (the default): the
    /// reading is current.
    fn reading_time(&self) -> Option<f64> {
        None
    }

    /// Actual body velocity `(v, omega)` (m/s, rad/s).
    fn body_velocity(&self) -> Command;

    /// Wheel speeds `[right, left]` (rad/s), as a sample reports them; a robot that reports
    /// only its twist can derive them from its wheel geometry.
    fn wheel_speeds(&self) -> [f64; 2];

    /// The command the robot holds (the last one set; [`Command::STOP`] at first).
    fn command(&self) -> Command;

    /// Hold `cmd` from `now` on (the robot was advanced to `now`). A non-finite command
    /// must act as [`Command::STOP`].
    fn set_command(&mut self, now: f64, cmd: Command);

    /// Whether the robot has come to rest (ends the coast after the run). By default: body
    /// speed under 0.1 mm/s and 1 mrad/s and both wheels under 0.01 rad/s.
    fn at_rest(&self) -> bool {
        let vel = self.body_velocity();
        let [w_r, w_l] = self.wheel_speeds();
        vel.v.abs() < 1e-4 && vel.omega.abs() < 1e-3 && w_r.abs().max(w_l.abs()) < 1e-2
    }

    /// After the run, stopped: advance to `t`, ahead of the session's clock, and return
    /// `true`, if the robot's time is the caller's to drive; `false` (the default) if it
    /// is not, as for a robot outside the process, which coasts in real time.
    fn coast_to(&mut self, t: f64) -> bool {
        let _ = t;
        false
    }

    /// Nothing is due before the tick at `next_tick`: idle work, such as integrating a copy
    /// of the robot ahead to that tick so that the tick's sample leaves sooner. It must not
    /// change the trajectory. By default nothing.
    fn handle_idle(&mut self, next_tick: f64) {
        let _ = next_tick;
    }

    /// Why the robot must not be driven now, if so: say, a robot outside the process whose
    /// latest reading is too old. The session then holds it stopped and counts the stop by
    /// this reason (`robot_stops` of the summary), once per onset. By default `None`.
    fn fault(&self) -> Option<&'static str> {
        None
    }

    /// Where [`Robot::pose`] (and so the rows and costs) comes from, for the summary:
    /// `ground_truth` (the default: a simulation), or the robot's own estimate, such as
    /// `odometry`.
    fn pose_source(&self) -> &'static str {
        "ground_truth"
    }
}

/// A boxed robot (`Box<dyn Robot + Send>`, chosen at run time) is a robot.
impl<R: Robot + ?Sized> Robot for Box<R> {
    fn advance_to(&mut self, now: f64) {
        (**self).advance_to(now)
    }
    fn pose(&self) -> Pose {
        (**self).pose()
    }
    fn measure(&mut self) -> Pose {
        (**self).measure()
    }
    fn reading_time(&self) -> Option<f64> {
        (**self).reading_time()
    }
    fn body_velocity(&self) -> Command {
        (**self).body_velocity()
    }
    fn wheel_speeds(&self) -> [f64; 2] {
        (**self).wheel_speeds()
    }
    fn command(&self) -> Command {
        (**self).command()
    }
    fn set_command(&mut self, now: f64, cmd: Command) {
        (**self).set_command(now, cmd)
    }
    fn at_rest(&self) -> bool {
        (**self).at_rest()
    }
    fn coast_to(&mut self, t: f64) -> bool {
        (**self).coast_to(t)
    }
    fn handle_idle(&mut self, next_tick: f64) {
        (**self).handle_idle(next_tick)
    }
    fn fault(&self) -> Option<&'static str> {
        (**self).fault()
    }
    fn pose_source(&self) -> &'static str {
        (**self).pose_source()
    }
}
