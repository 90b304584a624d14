//! The standard ROS 2 messages as serde types, laid out field for field as their `.msg`
//! definitions so that CDR encodes them as a ROS 2 node would: `builtin_interfaces/Time`,
//! `std_msgs/Header`, `geometry_msgs` (points, poses, twists, transforms, covariances),
//! `nav_msgs/Odometry` and `Path`, `tf2_msgs/TFMessage`. One copy, shared by the MCAP
//! recorder and the ROS 2 bridge; with their conversion to and from the runtime's planar
//! [`geom::Pose`] and [`Command`] (`x`, `y`, yaw; `linear.x`, `angular.z`).

use proto::geom::{self, Command};
use serde::de::{Error as _, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The odometry frame (REP 105).
pub const ODOM_FRAME: &str = "odom";
/// The robot's body frame (REP 105).
pub const BASE_FRAME: &str = "base_link";

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since an epoch (the Unix epoch, or a recording's); seconds saturate
    /// at `i32::MAX`.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Vector3` (the same three doubles as a point).
pub type Vector3 = Point;

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// A rotation by `yaw` (rad) about z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (yaw / 2.0).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// Its yaw (rotation about z), in (-pi, pi].
    pub fn yaw(&self) -> f64 {
        let siny = 2.0 * (self.w * self.z + self.x * self.y);
        let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        siny.atan2(cosy)
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

impl Pose {
    /// A planar pose: `(x, y)` in m, heading `phi` in rad.
    pub fn planar(p: geom::Pose) -> Self {
        Self {
            position: Point {
                x: p.x,
                y: p.y,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(p.phi),
        }
    }

    /// The planar pose it carries (`x`, `y`, yaw).
    pub fn to_planar(&self) -> geom::Pose {
        geom::Pose::new(self.position.x, self.position.y, self.orientation.yaw())
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

impl Twist {
    /// A unicycle's twist: `v` (m/s) along x, `omega` (rad/s) about z, as given.
    pub fn unicycle(c: Command) -> Self {
        Self {
            linear: Vector3 {
                x: c.v,
                ..Vector3::default()
            },
            angular: Vector3 {
                z: c.omega,
                ..Vector3::default()
            },
        }
    }

    /// The twist to send for a command: its [`Twist::unicycle`], or the zero twist when
    /// the command is not finite.
    pub fn from_command(cmd: Command) -> Self {
        if cmd.v.is_finite() && cmd.omega.is_finite() {
            Self::unicycle(cmd)
        } else {
            Self::default()
        }
    }

    /// The planar command it carries (`linear.x`, `angular.z`).
    pub fn command(&self) -> Command {
        Command::new(self.linear.x, self.angular.z)
    }
}

/// `geometry_msgs/TwistStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

/// A row-major 6x6 covariance (`float64[36]`: a fixed array, no length on the wire).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 doubles")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, x) in c.iter_mut().enumerate() {
                    *x = seq
                        .next_element()?
                        .ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}

/// `nav_msgs/Odometry`: the pose in `header.frame_id`, the twist in `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

impl Odometry {
    /// The odometry of a planar robot at `pose` moving at `vel` (body frame), stamped
    /// `stamp`, in `odom` -> `base_link`.
    pub fn planar(stamp: Time, pose: geom::Pose, vel: Command) -> Self {
        Self {
            header: Header {
                stamp,
                frame_id: ODOM_FRAME.into(),
            },
            child_frame_id: BASE_FRAME.into(),
            pose: PoseWithCovariance {
                pose: Pose::planar(pose),
                covariance: Covariance::default(),
            },
            twist: TwistWithCovariance {
                twist: Twist::from_command(vel),
                covariance: Covariance::default(),
            },
        }
    }

    /// The planar pose it reports (`x`, `y`, yaw).
    pub fn pose(&self) -> geom::Pose {
        self.pose.pose.to_planar()
    }

    /// The planar body velocity it reports (`linear.x`, `angular.z`).
    pub fn velocity(&self) -> Command {
        self.twist.twist.command()
    }
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavPath {
    pub header: Header,
    pub poses: Vec<PoseStamped>,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl Transform {
    /// The transform that places a child frame at `pose`.
    pub fn of_pose(pose: Pose) -> Self {
        Self {
            translation: pose.position,
            rotation: pose.orientation,
        }
    }
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl TfMessage {
    /// The one transform `odom` -> `base_link` of a planar robot at `pose` (REP 105).
    pub fn odom_to_base(stamp: Time, pose: geom::Pose) -> Self {
        Self {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp,
                    frame_id: ODOM_FRAME.into(),
                },
                child_frame_id: BASE_FRAME.into(),
                transform: Transform::of_pose(Pose::planar(pose)),
            }],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips_through_the_quaternion() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            assert!(
                (Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12,
                "{yaw}"
            );
        }
    }

    #[test]
    fn a_non_finite_command_is_the_zero_twist() {
        assert_eq!(
            Twist::from_command(Command::new(f64::NAN, 1.0)),
            Twist::default()
        );
        let t = Twist::from_command(Command::new(0.2, -0.3));
        assert_eq!(t.command(), Command::new(0.2, -0.3));
    }

    #[test]
    fn odometry_carries_the_planar_pose_and_velocity() {
        let o = Odometry::planar(
            Time::default(),
            geom::Pose::new(1.0, -2.0, 0.7),
            Command::new(0.3, 0.1),
        );
        assert!((o.pose().phi - 0.7).abs() < 1e-12);
        assert_eq!((o.pose().x, o.pose().y), (1.0, -2.0));
        assert_eq!(o.velocity(), Command::new(0.3, 0.1));
        assert_eq!(o.child_frame_id, BASE_FRAME);
    }

    #[test]
    fn time_splits_nanoseconds_and_saturates() {
        assert_eq!(Time::from_ns(3_000_000_005), Time { sec: 3, nanosec: 5 });
        assert_eq!(Time::from_ns(u64::MAX).sec, i32::MAX);
    }
}
