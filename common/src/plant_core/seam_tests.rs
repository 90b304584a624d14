//! The session over a robot that is not the UGV model: a kinematic test robot that
//! follows its command at once, reports a measured pose apart from its true one, may
//! report late and may not coast ahead of the clock (as a robot outside the process).

use super::tests::sensor;
use super::*;
use crate::path::Path;
use proto::geom::{Command, Pose};
use proto::wire::{Packet, SensorPacket, FLAG_DONE};

/// Wheel radius and half track of the test robot's wheel speeds (m).
const R: f64 = 0.1;
const B: f64 = 0.2;

/// A unicycle whose velocity is its command (but, with `coasts`, a stop leaves it rolling
/// at half its speed more each coast step); the session's only view of it is the trait.
#[derive(Debug, Default)]
struct TestRobot {
    t: f64,
    pose: Pose,
    cmd: Command,
    vel: Command,
    /// Every `set_command`: (instant, command).
    commands: Vec<(f64, Command)>,
    /// Every `handle_idle`'s next tick.
    idle: Vec<f64>,
    /// Added to x by `measure` (a measurement the session must send as it is).
    measure_dx: f64,
    /// The report is this much older than `advance_to`'s instant (s).
    lag: Option<f64>,
    /// `coast_to` is accepted (the robot's time is the caller's).
    coasts: bool,
    /// The fault it reports, if any (set by the test while the session holds the robot).
    fault: std::sync::Arc<std::sync::Mutex<Option<&'static str>>>,
}

impl Robot for TestRobot {
    fn advance_to(&mut self, now: f64) {
        if now > self.t {
            let dt = now - self.t;
            let (v, w) = (self.vel.v, self.vel.omega);
            self.pose.x += v * self.pose.phi.cos() * dt;
            self.pose.y += v * self.pose.phi.sin() * dt;
            self.pose.phi += w * dt;
            self.t = now;
        }
    }
    fn pose(&self) -> Pose {
        self.pose
    }
    fn measure(&mut self) -> Pose {
        Pose::new(self.pose.x + self.measure_dx, self.pose.y, self.pose.phi)
    }
    fn reading_time(&self) -> Option<f64> {
        self.lag.map(|lag| self.t - lag)
    }
    fn body_velocity(&self) -> Command {
        self.vel
    }
    fn wheel_speeds(&self) -> [f64; 2] {
        let (v, w) = (self.vel.v, self.vel.omega);
        [(v + B * w) / R, (v - B * w) / R]
    }
    fn command(&self) -> Command {
        self.cmd
    }
    fn set_command(&mut self, now: f64, cmd: Command) {
        self.commands.push((now, cmd));
        self.cmd = cmd;
        if !(self.coasts && cmd == Command::STOP) {
            self.vel = cmd;
        }
    }
    fn coast_to(&mut self, t: f64) -> bool {
        if self.coasts {
            self.advance_to(t);
            self.vel = Command::new(self.vel.v / 2.0, self.vel.omega / 2.0);
        }
        self.coasts
    }
    fn handle_idle(&mut self, next_tick: f64) {
        self.idle.push(next_tick);
    }
    fn fault(&self) -> Option<&'static str> {
        *self.fault.lock().unwrap()
    }
    fn pose_source(&self) -> &'static str {
        "odometry"
    }
}

fn session(robot: TestRobot) -> PlantSession<TestRobot> {
    PlantSession::with_robot(PlantConfig::default(), robot, Path::straight(1.0).unwrap())
}

fn answer(s: &SensorPacket, cmd: Command, flags: u8) -> Vec<u8> {
    super::tests::encoded(&Packet::Control(super::tests::answer_to(s, cmd, flags)))
}

/// Tick to `until`, answering every sample `rtt` later with `cmd`.
fn drive<R: Robot>(p: &mut PlantSession<R>, until: f64, rtt: f64, cmd: Command) {
    let mut pending: Option<(f64, SensorPacket)> = None;
    while let Some(tick) = p.poll_timeout() {
        if tick > until {
            break;
        }
        match pending.take() {
            Some((t, s)) if t <= tick => {
                p.handle_datagram(t, &answer(&s, cmd, 0));
            }
            other => pending = other,
        }
        p.handle_timeout(tick);
        if let Some(b) = p.poll_transmit() {
            pending = Some((tick + rtt, sensor(&b)));
        }
        p.handle_idle();
    }
}

#[test]
fn samples_carry_the_robots_measurement_and_rows_its_pose() {
    let mut p = session(TestRobot {
        pose: Pose::new(0.0, 0.02, 0.0),
        measure_dx: 0.5,
        ..TestRobot::default()
    });
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    assert_eq!(s1.pose, Pose::new(0.5, 0.02, 0.0), "the measured pose");
    assert_eq!(s1.applied, Command::STOP);
    assert!(p.handle_datagram(0.03, &answer(&s1, Command::new(0.2, 0.5), 0)));
    p.handle_timeout(0.04);
    let s2 = sensor(&p.poll_transmit().unwrap());
    assert_eq!(s2.applied, Command::new(0.2, 0.5));
    assert_eq!(s2.wheel_speeds, [(0.2 + B * 0.5) / R, (0.2 - B * 0.5) / R]);
    let rows: Vec<TrajectoryRow> = std::iter::from_fn(|| p.poll_row()).collect();
    let last = rows.last().unwrap();
    assert_eq!(
        last.pose,
        p.robot().pose(),
        "rows carry the robot's own pose"
    );
    assert_eq!(
        (last.vel, last.cmd),
        (Command::new(0.2, 0.5), Command::new(0.2, 0.5))
    );
    assert!((last.dist - p.robot().pose().y.abs()).abs() < 1e-12);
}

#[test]
fn commands_reach_the_robot_at_their_arrival_and_idle_time_is_offered() {
    let mut p = session(TestRobot::default());
    drive(&mut p, 0.5, 0.025, Command::new(0.3, 0.0));
    let r = p.robot();
    assert_eq!(r.commands.first(), Some(&(0.025, Command::new(0.3, 0.0))));
    assert_eq!(r.commands.len() as u64, p.counters().commands_applied);
    assert!(r.commands.windows(2).all(|w| w[0].0 < w[1].0));
    // After each tick, idle time up to the next one.
    assert_eq!(r.idle.first(), Some(&0.01));
    assert!(
        (r.pose.x - 0.3 * (0.5 - 0.025)).abs() < 1e-9,
        "{:?}",
        r.pose
    );
    assert!((p.last_rtt().unwrap() - 0.025).abs() < 1e-12);
}

#[test]
fn the_watchdog_stops_the_robot_with_a_zero_command() {
    let mut p = session(TestRobot::default());
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    assert!(p.handle_datagram(0.02, &answer(&s1, Command::new(0.1, 0.0), 0)));
    // Nothing answers from now on.
    while p.time() < 1.2 {
        let t = p.poll_timeout().unwrap();
        p.handle_timeout(t);
        while p.poll_transmit().is_some() {}
    }
    assert_eq!(p.counters().watchdog_stops, 1);
    let &(at, cmd) = p.robot().commands.last().unwrap();
    assert_eq!(cmd, Command::STOP);
    assert!(at > 1.02 && at < 1.04, "stopped at {at}");
    assert!(p.counters().resends > 0);
    assert!(p.finished().is_none(), "the session goes on sampling");
}

#[test]
fn the_goal_ends_the_run_with_a_zero_command_and_no_coast_ahead_of_the_clock() {
    let mut p = session(TestRobot::default());
    drive(&mut p, 10.0, 0.02, Command::new(0.5, 0.0));
    let f = p.finished().unwrap();
    assert_eq!((f.why, f.reached_goal), (FinishReason::Goal, true));
    assert_eq!(p.robot().commands.last().unwrap().1, Command::STOP);
    assert_eq!(p.poll_timeout(), None);
    // The robot cannot coast ahead of the clock: no rows after the finish, no coast.
    let rows: Vec<TrajectoryRow> = std::iter::from_fn(|| p.poll_row()).collect();
    assert_eq!(rows.last().unwrap().t, f.t);
    let s = p.summary();
    assert_eq!(
        (s.coast_m, s.j2, s.final_pose),
        (0.0, f.t, p.robot().pose())
    );
    assert!(s.final_pose.x >= 1.0 - 0.05);
}

#[test]
fn a_robot_that_coasts_ahead_is_settled_until_at_rest() {
    let mut p = session(TestRobot {
        coasts: true,
        ..TestRobot::default()
    });
    drive(&mut p, 0.3, 0.02, Command::new(0.5, 0.0));
    p.stop(0.3);
    assert_eq!(p.finished().unwrap().why, FinishReason::Stopped);
    assert_eq!(p.robot().command(), Command::STOP);
    // Rolling on at 0.5, 0.25, ... m/s for a period each, until under 0.1 mm/s: 13 rows
    // after the one at the stop, covering 0.01 * (0.5 + 0.25 + ...) < 0.01 m.
    let rows: Vec<TrajectoryRow> = std::iter::from_fn(|| p.poll_row()).collect();
    let after: Vec<&TrajectoryRow> = rows.iter().filter(|r| r.t > 0.3).collect();
    assert_eq!(after.len(), 13, "{after:?}");
    assert!(after.iter().all(|r| r.cmd == Command::STOP));
    assert!(p.robot().at_rest());
    let coast = p.summary().coast_m;
    assert!(coast > 0.0099 && coast < 0.01, "coast {coast}");
    assert!((p.time() - (0.3 + 13.0 * 0.01)).abs() < 1e-9);
}

#[test]
fn the_controllers_done_flag_and_stop_end_the_run_with_a_zero_command() {
    let mut p = session(TestRobot::default());
    p.handle_timeout(0.0);
    let s1 = sensor(&p.poll_transmit().unwrap());
    assert!(p.handle_datagram(0.02, &answer(&s1, Command::new(0.4, 0.0), FLAG_DONE)));
    let f = p.finished().unwrap();
    assert_eq!(
        (f.why, f.reached_goal),
        (FinishReason::ControllerDone, false)
    );
    assert_eq!(p.robot().command(), Command::STOP);
    let mut q = session(TestRobot::default());
    q.handle_timeout(0.0);
    q.stop(0.005);
    assert_eq!(q.finished().unwrap().why, FinishReason::Stopped);
    assert_eq!(q.robot().commands, vec![(0.005, Command::STOP)]);
}

#[test]
fn a_late_report_dates_its_sample_so_the_rtt_covers_its_age() {
    let mut p = session(TestRobot {
        lag: Some(0.004),
        ..TestRobot::default()
    });
    p.handle_timeout(0.01);
    let s1 = sensor(&p.poll_transmit().unwrap());
    assert_eq!(s1.sample_time_ns, secs_to_ns(0.006));
    assert_eq!(s1.header.send_time_ns, secs_to_ns(0.01));
    assert!(p.handle_datagram(0.03, &answer(&s1, Command::new(0.1, 0.0), 0)));
    assert!((p.last_rtt().unwrap() - 0.024).abs() < 1e-12);
}

#[test]
fn a_boxed_robot_chosen_at_run_time_drives_the_same_session() {
    let robot: Box<dyn Robot + Send> = Box::new(TestRobot::default());
    let mut p =
        PlantSession::with_robot(PlantConfig::default(), robot, Path::straight(1.0).unwrap());
    drive(&mut p, 10.0, 0.02, Command::new(0.5, 0.0));
    assert_eq!(p.finished().unwrap().why, FinishReason::Goal);
    assert_eq!(p.robot().command(), Command::STOP);
}

#[test]
fn a_faulted_robot_is_held_stopped_and_each_onset_counted() {
    let fault = std::sync::Arc::new(std::sync::Mutex::new(None));
    let mut p = session(TestRobot {
        fault: fault.clone(),
        ..TestRobot::default()
    });
    let go = Command::new(0.3, 0.0);
    drive(&mut p, 0.2, 0.02, go);
    assert_eq!(p.robot().cmd, go);
    *fault.lock().unwrap() = Some("stale_odometry");
    drive(&mut p, 0.5, 0.02, go);
    let during: Vec<_> = p.robot().commands.iter().filter(|c| c.0 > 0.2).collect();
    assert!(!during.is_empty());
    assert!(
        during.iter().all(|c| c.1 == Command::STOP),
        "held stopped: {during:?}"
    );
    assert!(p.counters().commands_applied > 10, "the loop goes on");
    *fault.lock().unwrap() = None;
    drive(&mut p, 0.7, 0.02, go);
    assert_eq!(p.robot().cmd, go, "driven again once the fault clears");
    *fault.lock().unwrap() = Some("stale_odometry");
    drive(&mut p, 0.8, 0.02, go);
    let s = p.summary();
    assert_eq!(s.robot_stops.get("stale_odometry"), 2, "one per onset");
    assert_eq!(s.pose_source, "odometry");
    assert_eq!(
        PlantCore::new(
            PlantConfig::default(),
            crate::ugv::UgvParams::ana2(),
            Path::straight(1.0).unwrap()
        )
        .summary()
        .pose_source,
        "ground_truth"
    );
}
