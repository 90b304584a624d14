//! What a plant session reports: a trajectory row per tick, how the run ended, its
//! counters, and the run's summary (`plant --summary-json`).

use crate::reservoir::Reservoir;
use proto::drops::DropCounters;
use proto::geom::{Command, Pose};

/// One trajectory row, logged at every sampling tick: the robot's pose as well as it is
/// known ([`super::Robot::pose`]: the ground truth of a simulation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    pub t: f64,
    pub pose: Pose,
    /// Actual body velocity.
    pub vel: Command,
    /// The held command.
    pub cmd: Command,
    /// Last measured RTT (s), NaN before the first.
    pub rtt: f64,
    /// Distance to the path (m).
    pub dist: f64,
    /// Arc length of the closest path point (m).
    pub progress: f64,
}

impl TrajectoryRow {
    pub const CSV_HEADER: &'static str = "t,x,y,phi,v,omega,v_ref,omega_ref,rtt,dist";

    /// The row as CSV (no newline): every field with six decimals (`{:.6}`).
    pub fn to_csv(&self) -> String {
        let mut s = Vec::with_capacity(128);
        self.push_csv(&mut s);
        // The formatter's text, digits, signs, points and commas: always UTF-8.
        String::from_utf8(s).unwrap_or_default()
    }

    /// Append [`TrajectoryRow::to_csv`]'s text to `out` (UTF-8), without a newline.
    pub fn push_csv(&self, out: &mut Vec<u8>) {
        let fields = [
            self.t,
            self.pose.x,
            self.pose.y,
            self.pose.phi,
            self.vel.v,
            self.vel.omega,
            self.cmd.v,
            self.cmd.omega,
            self.rtt,
            self.dist,
        ];
        for (i, x) in fields.into_iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            crate::decimal::push_fixed6_bytes(out, x);
        }
    }
}

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finish {
    pub reached_goal: bool,
    /// Plant time at the end (s).
    pub t: f64,
    pub why: FinishReason,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FinishReason {
    /// The robot's position arrived at the goal.
    Goal,
    /// The controller flagged the path done.
    ControllerDone,
    /// `max_time` elapsed.
    Timeout,
    /// The caller stopped the run (shutdown).
    Stopped,
}

/// Counters kept by the plant session.
#[derive(Debug, Clone, Default)]
pub struct PlantCounters {
    pub samples: u64,
    pub resends: u64,
    pub commands_applied: u64,
    pub watchdog_stops: u64,
    /// Plans ([`PlantConfig::track_plans`](super::PlantConfig)) run past their last point
    /// (the robot then stops).
    pub plan_ends: u64,
    /// Cookie replies taken (a keyed controller's address check, `proto::cookie`).
    pub cookies: u64,
    /// Datagrams handed to the session ([`super::PlantSession::handle_datagram`]), and
    /// those it took as a command. Each of the others is a cookie or a drop with its
    /// reason (a held command later overtaken is counted once more, as `superseded`).
    pub datagrams: u64,
    pub accepted: u64,
    pub drops: DropCounters,
    /// Stops the robot asked for ([`super::Robot::fault`]), by reason.
    pub robot_stops: DropCounters,
    /// Every RTT measured (s), in bounded memory: exact count, mean, std, min and max;
    /// quantiles exact up to [`RTT_SAMPLE_KEPT`] RTTs, from a uniform sample beyond.
    pub rtt: Reservoir,
}

/// RTTs sampled for the quantiles of the summary (160 kB; 200 s of a run at 10 ms exactly).
pub const RTT_SAMPLE_KEPT: usize = 20_000;

/// Drop reasons that are not malformed datagrams.
pub(super) const NON_MALFORMED: &[&str] = &[
    "stale",
    "superseded",
    "wrong_source",
    "wrong_kind",
    "wrong_plant",
    "wrong_epoch",
    "after_finish",
    "unknown_sample",
    "echo_mismatch",
];

/// The plant's run summary (`plant --summary-json`). Seconds and metres.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PlantSummary {
    pub reached_goal: bool,
    pub finish: Option<String>,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub j1: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub j2: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub j: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub w1: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub w2: f64,
    pub samples: u64,
    pub commands_applied: u64,
    pub resends: u64,
    /// Datagrams the session was handed, those taken as commands, and cookie replies
    /// taken: `datagrams` = `accepted` + `cookies` + the drops counted on arrival.
    pub datagrams: u64,
    pub accepted: u64,
    pub cookies: u64,
    pub watchdog_stops: u64,
    /// Plans run past their last point (the robot then stopped).
    pub plan_ends: u64,
    /// Stops for a fault of the robot (`stale_odometry`, ...), by reason.
    pub robot_stops: DropCounters,
    /// Where the pose of the rows, the costs and `final_pose` comes from:
    /// `ground_truth` (a simulation) or `odometry` (a real robot has no ground truth).
    pub pose_source: String,
    pub rtt_count: u64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub rtt_mean_s: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub rtt_std_s: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub rtt_p50_s: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub rtt_p99_s: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub rtt_min_s: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub rtt_max_s: f64,
    pub dropped_malformed: u64,
    pub dropped_stale: u64,
    pub drops: DropCounters,
    pub path: String,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub path_length_m: f64,
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub period_s: f64,
    /// The robot's pose at the end (after the coast).
    pub final_pose: Pose,
    /// Distance the robot coasted from the end of the run to rest (m); 0 for a robot that
    /// cannot coast ahead of the clock ([`super::Robot::coast_to`]).
    #[serde(deserialize_with = "crate::stats::nan_if_null")]
    pub coast_m: f64,
    /// Labels given by the caller (the plant cannot know them).
    pub middleware: String,
    pub rtt_model: String,
}
