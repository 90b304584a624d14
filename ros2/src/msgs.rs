//! The ROS 2 messages the bridge speaks: `geometry_msgs/Twist` and `TwistStamped`,
//! `nav_msgs/Odometry` and `tf2_msgs/TFMessage`, as their CDR layout, with their conversion
//! to and from the runtime's planar pose and command. One copy, [`common::ros_msgs`] (the
//! recorder writes the same types), re-exported here.

pub use common::ros_msgs::*;

/// `geometry_msgs/Pose`, named apart from the runtime's planar [`proto::geom::Pose`].
pub type PoseMsg = Pose;

/// The wall-clock instant as a message stamp (the ROS 2 clock: nanoseconds since the Unix
/// epoch).
pub fn stamp_now() -> Time {
    let ns = ros2_client::builtin_interfaces::Time::now().to_nanos();
    Time::from_ns(u64::try_from(ns).unwrap_or(0))
}
