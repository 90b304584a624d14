//! The plant's ROS 2 bridge (docs/ROS2.md): a ROS 2 robot reached over DDS, behind the
//! session's [`Robot`] trait. It has no ground truth: its pose is its odometry.
//!
//! * Odometry (`nav_msgs/Odometry` on `--odom-topic`) is taken in by a listener thread as
//!   it arrives, stamped with its arrival instant; at each event the session sees the
//!   newest one ([`Robot::advance_to`]): pose from its pose (x, y, yaw), body velocity from
//!   its twist (`linear.x`, `angular.z`), and wheel speeds from that twist through the
//!   robot file's wheel geometry, `w_r = (v + b1 omega)/r`, `w_l = (v - b1 omega)/r`.
//!   Samples are dated by the reading's arrival ([`Robot::reading_time`]).
//! * Each command the session applies is published at once as a `Twist` (or
//!   `TwistStamped`) on `--cmd-topic`; so is the zero command of every stop (watchdog,
//!   goal, `FLAG_DONE`, shutdown), and a zero twist when the robot is dropped (any exit,
//!   an error or a panic included).
//! * Odometry older than `max_age` (or none yet) is a fault ([`Robot::fault`]:
//!   `stale_odometry`): the robot publishes a zero twist at once, holds it whatever
//!   command comes, and the session counts the stop; fresh odometry lifts it, and the
//!   next command drives again.
//! * Odometry that does not decode, or carries a non-finite pose or twist, is not taken
//!   and is counted ([`BridgeCounters`]).

use common::plant_core::Robot;
use common::ugv::UgvParams;
use proto::geom::{Command, Pose};
use ros2::{msgs::Odometry, CmdPublisher, Listener, Ros2Args, Ros2Error, Ros2Node};
use serde::Serialize;
use shell::Clock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The fault reason of odometry older than the allowed age.
pub const STALE_ODOMETRY: &str = "stale_odometry";

/// One odometry reading as it arrived.
#[derive(Debug, Clone, Copy)]
struct Reading {
    pose: Pose,
    vel: Command,
    at: Instant,
}

/// The newest reading, shared with the listener thread.
#[derive(Default)]
struct Latest {
    reading: Mutex<Option<Reading>>,
    arrived: Condvar,
    received: AtomicU64,
    rejected: AtomicU64,
    /// How long DDS took to deliver each reading (s; the first [`DELIVERY_KEPT`]).
    delivery: Mutex<Vec<f64>>,
}

impl Latest {
    /// Take odometry `o` (delivered by DDS in `delivery` s, if it says) as the newest
    /// reading, unless its pose or twist is not finite.
    fn take(&self, o: Odometry, delivery: Option<f64>) {
        let (pose, vel) = (o.pose(), o.velocity());
        let finite = [pose.x, pose.y, pose.phi, vel.v, vel.omega]
            .iter()
            .all(|x| x.is_finite());
        if !finite {
            self.rejected.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let at = Instant::now();
        *self.reading.lock().unwrap_or_else(|e| e.into_inner()) = Some(Reading { pose, vel, at });
        self.received.fetch_add(1, Ordering::Relaxed);
        self.arrived.notify_all();
        if let Some(d) = delivery {
            let mut v = self.delivery.lock().unwrap_or_else(|e| e.into_inner());
            if v.len() < DELIVERY_KEPT {
                v.push(d);
            }
        }
    }

    /// The first reading, waiting up to `wait` for it.
    fn wait_first(&self, wait: Duration) -> Option<Reading> {
        let guard = self.reading.lock().unwrap_or_else(|e| e.into_inner());
        let (guard, _) = self
            .arrived
            .wait_timeout_while(guard, wait, |r| r.is_none())
            .unwrap_or_else(|e| e.into_inner());
        *guard
    }
}

/// Delivery times kept (an hour of odometry at 50 Hz).
const DELIVERY_KEPT: usize = 180_000;

/// What the bridge saw and did (`plant --summary-json`, key `ros2`).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct BridgeCounters {
    /// Odometry messages taken in.
    pub odometry_received: u64,
    /// Odometry messages not taken: undecodable, or a non-finite pose or twist.
    pub odometry_rejected: u64,
    /// Twists published (every command and every stop).
    pub twists_published: u64,
    pub publish_errors: u64,
    /// From an odometry message's publication (its writer's time stamp) to the bridge
    /// holding it (s): DDS's share of a reading's age, on one host comparable clocks.
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub odom_delivery_p50_s: f64,
    #[serde(deserialize_with = "common::stats::nan_if_null")]
    pub odom_delivery_p99_s: f64,
}

/// A ROS 2 robot over DDS (see the module docs).
pub struct Ros2Robot {
    // Fields drop in order: the listener's thread first, the node (the participant) last.
    listener: Option<Listener>,
    latest: Arc<Latest>,
    clock: Clock,
    reading: Reading,
    t: f64,
    cmd: Command,
    max_age: f64,
    stale: bool,
    /// The robot's kinematics (its wheel radius and half track).
    drive: common::ugv::DiffDrive,
    publisher: CmdPublisher,
    published: u64,
    publish_errors: u64,
    _node: Ros2Node,
}

impl Ros2Robot {
    /// Join the domain of `args`, publish a zero twist, and wait up to `wait` for the first
    /// odometry. `params` gives the wheel geometry; odometry older than `max_age` seconds
    /// stops the robot. The robot's clock starts now (see [`Ros2Robot::clock`]).
    pub fn connect(
        args: &Ros2Args,
        params: &UgvParams,
        max_age: f64,
        wait: Duration,
    ) -> Result<Self, Ros2Error> {
        let mut node = Ros2Node::new(args, "ispace_plant")?;
        let publisher = node.cmd_publisher()?;
        let sub = node.odom_subscription()?;
        let latest = Arc::new(Latest::default());
        let shared = latest.clone();
        let bad = latest.clone();
        let listener = Listener::spawn(
            "odom",
            sub,
            move |o: Odometry, delivery: Option<f64>| shared.take(o, delivery),
            move || {
                bad.rejected.fetch_add(1, Ordering::Relaxed);
            },
        );
        let mut robot = Ros2Robot {
            listener: Some(listener),
            latest,
            clock: Clock::start(),
            reading: Reading {
                pose: Pose::default(),
                vel: Command::STOP,
                at: Instant::now(),
            },
            t: 0.0,
            cmd: Command::STOP,
            max_age,
            stale: true,
            drive: common::ugv::DiffDrive::of(params),
            publisher,
            published: 0,
            publish_errors: 0,
            _node: node,
        };
        robot.publish(Command::STOP);
        let first = robot.latest.wait_first(wait);
        let Some(first) = first else {
            return Err(Ros2Error(format!(
                "no odometry on {} (domain {}, namespace {}) within {:.0} s",
                args.odom_topic,
                args.ros_domain_id,
                args.namespace,
                wait.as_secs_f64()
            )));
        };
        robot.reading = first;
        robot.clock = Clock::start();
        robot.stale = false;
        Ok(robot)
    }

    /// The clock the robot dates its readings on: the session must run on it (its zero is
    /// the end of [`Ros2Robot::connect`]).
    pub fn clock(&self) -> Clock {
        self.clock
    }

    /// What the bridge saw and did so far.
    pub fn counters(&self) -> BridgeCounters {
        let d = common::stats::summarize(
            &self
                .latest
                .delivery
                .lock()
                .unwrap_or_else(|e| e.into_inner()),
        );
        BridgeCounters {
            odom_delivery_p50_s: d.p50,
            odom_delivery_p99_s: d.p99,
            odometry_received: self.latest.received.load(Ordering::Relaxed),
            odometry_rejected: self.latest.rejected.load(Ordering::Relaxed),
            twists_published: self.published,
            publish_errors: self.publish_errors,
        }
    }

    fn publish(&mut self, cmd: Command) {
        match self.publisher.publish(cmd) {
            Ok(()) => self.published += 1,
            Err(e) => {
                self.publish_errors += 1;
                tracing::warn!("{e}");
            }
        }
    }

    fn age(&self) -> f64 {
        self.t - self.clock.time_of(self.reading.at)
    }
}

impl Robot for Ros2Robot {
    fn advance_to(&mut self, now: f64) {
        if now > self.t {
            self.t = now;
        }
        if let Some(r) = *self
            .latest
            .reading
            .lock()
            .unwrap_or_else(|e| e.into_inner())
        {
            self.reading = r;
        }
        let stale = self.age() > self.max_age;
        if stale && !self.stale {
            // Stop at once, not at the session's next look.
            self.cmd = Command::STOP;
            self.publish(Command::STOP);
        }
        self.stale = stale;
    }

    fn pose(&self) -> Pose {
        self.reading.pose
    }

    fn reading_time(&self) -> Option<f64> {
        let at = self.clock.time_of(self.reading.at);
        (at < self.t).then_some(at)
    }

    fn body_velocity(&self) -> Command {
        self.reading.vel
    }

    fn wheel_speeds(&self) -> [f64; 2] {
        self.drive.wheel_speeds(self.reading.vel)
    }

    fn command(&self) -> Command {
        self.cmd
    }

    fn set_command(&mut self, _now: f64, cmd: Command) {
        let finite = cmd.v.is_finite() && cmd.omega.is_finite();
        self.cmd = if finite && !self.stale {
            cmd
        } else {
            Command::STOP
        };
        self.publish(self.cmd);
    }

    fn fault(&self) -> Option<&'static str> {
        self.stale.then_some(STALE_ODOMETRY)
    }

    fn pose_source(&self) -> &'static str {
        "odometry"
    }
}

impl Drop for Ros2Robot {
    /// Whatever ends the process: the robot gets a zero twist, and the writer a moment to
    /// deliver it before the participant leaves.
    fn drop(&mut self) {
        self.listener.take();
        self.publish(Command::STOP);
        std::thread::sleep(Duration::from_millis(50));
        self.publish(Command::STOP);
    }
}
