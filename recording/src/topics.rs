//! The channels of a recording: topic, message type, and what it holds (the table of
//! docs/RECORDING.md). Every topic but `/tf` carries the plant id (`/plant_<id>/...`), so
//! one file holds a fleet; TF frames are `map` and `plant_<id>/base_link`.

/// One kind of channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    GroundTruthPose,
    GroundTruthOdom,
    GroundTruthTwist,
    Tf,
    MeasuredPose,
    Path,
    AppliedCommand,
    CommandTwist,
    Cost,
    Gsm,
    PredictedPose,
    Packets,
    PacketEvents,
    AppliedDelay,
}

/// A channel's topic below `/plant_<id>/` (or the whole topic for `/tf`), its message
/// type, and what it holds.
pub struct Topic {
    pub kind: Kind,
    pub suffix: &'static str,
    pub schema: &'static str,
    pub about: &'static str,
}

pub const TOPICS: &[Topic] = &[
    Topic {
        kind: Kind::GroundTruthPose,
        suffix: "ground_truth/pose",
        schema: "geometry_msgs/PoseStamped",
        about: "the robot's true pose at every sampling tick (m, rad as a yaw quaternion), frame `map`",
    },
    Topic {
        kind: Kind::GroundTruthOdom,
        suffix: "ground_truth/odom",
        schema: "nav_msgs/Odometry",
        about: "the same pose with the body velocity (m/s, rad/s), child frame `plant_<id>/base_link`, every tenth tick by default (covariances zero, said once in the channel's metadata)",
    },
    Topic {
        kind: Kind::GroundTruthTwist,
        suffix: "ground_truth/twist",
        schema: "geometry_msgs/TwistStamped",
        about: "the robot's true body velocity at every sampling tick (m/s, rad/s), frame `plant_<id>/base_link`",
    },
    Topic {
        kind: Kind::Tf,
        suffix: "/tf",
        schema: "tf2_msgs/TFMessage",
        about: "`map` -> `plant_<id>/base_link` at every tick (the 3-D view's robot)",
    },
    Topic {
        kind: Kind::MeasuredPose,
        suffix: "measured/pose",
        schema: "geometry_msgs/PoseStamped",
        about: "the pose the plant sent (camera noise included), stamped with the sample's instant",
    },
    Topic {
        kind: Kind::Path,
        suffix: "path",
        schema: "nav_msgs/Path",
        about: "the reference path, once at the start (points every 2 cm)",
    },
    Topic {
        kind: Kind::AppliedCommand,
        suffix: "command/applied",
        schema: "ispace_msgs/AppliedCommand",
        about: "every command the plant applied (m/s, rad/s), with the sample it answered and the RTT it closed (s)",
    },
    Topic {
        kind: Kind::CommandTwist,
        suffix: "command/twist",
        schema: "geometry_msgs/TwistStamped",
        about: "the same command as a twist, stamped with the answered sample's instant",
    },
    Topic {
        kind: Kind::Cost,
        suffix: "cost",
        schema: "ispace_msgs/Cost",
        about: "distance to the path (m), J1 (m s), J2 (s) and J as they accumulate, every tick",
    },
    Topic {
        kind: Kind::Gsm,
        suffix: "gsm/state",
        schema: "ispace_msgs/GsmState",
        about: "per sample: tau_hat (s), the predicted pose, the tracker's curvature (1/m), K_new (m/s), the tracker's and the scheduled command",
    },
    Topic {
        kind: Kind::PredictedPose,
        suffix: "gsm/predicted_pose",
        schema: "geometry_msgs/PoseStamped",
        about: "the FP's predicted pose, stamped with the sample's instant",
    },
    Topic {
        kind: Kind::Packets,
        suffix: "network/packets",
        schema: "ispace_msgs/Packet",
        about: "every datagram delivered, both directions: publish time = send, log time = arrival, delay (s)",
    },
    Topic {
        kind: Kind::PacketEvents,
        suffix: "network/events",
        schema: "ispace_msgs/PacketEvent",
        about: "one process's file only: each datagram it sent or received (`ispace run` joins them into `network/packets`)",
    },
    Topic {
        kind: Kind::AppliedDelay,
        suffix: "network/applied_delay",
        schema: "ispace_msgs/AppliedDelay",
        about: "the delay (s) the network's core applied to each datagram, at its arrival at the network",
    },
];

impl Kind {
    pub fn topic(self) -> &'static Topic {
        TOPICS
            .iter()
            .find(|t| t.kind == self)
            .unwrap_or_else(|| unreachable!("every kind has a topic"))
    }

    /// The topic of this channel for plant `plant_id`.
    pub fn name(self, plant_id: u32) -> String {
        let t = self.topic();
        if t.suffix.starts_with('/') {
            t.suffix.to_string()
        } else {
            format!("/plant_{plant_id}/{}", t.suffix)
        }
    }

    /// The kind of a topic name and its plant id (`None` for a topic not of a recording).
    pub fn parse(topic: &str) -> Option<(Kind, u32)> {
        if topic == "/tf" {
            return Some((Kind::Tf, 0));
        }
        let rest = topic.strip_prefix("/plant_")?;
        let (id, suffix) = rest.split_once('/')?;
        let id = id.parse().ok()?;
        TOPICS
            .iter()
            .find(|t| t.suffix == suffix)
            .map(|t| (t.kind, id))
    }
}

/// The TF frame of plant `plant_id`'s body.
pub fn base_link(plant_id: u32) -> String {
    format!("plant_{plant_id}/base_link")
}

/// The world frame.
pub const MAP: &str = "map";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_round_trip() {
        for t in TOPICS {
            let name = t.kind.name(7);
            let (k, id) = Kind::parse(&name).unwrap();
            assert_eq!(k, t.kind);
            assert_eq!(id, if t.kind == Kind::Tf { 0 } else { 7 });
        }
        assert_eq!(Kind::parse("/plant_x/cost"), None);
    }
}
