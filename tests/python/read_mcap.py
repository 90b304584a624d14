"""Read a recording with the Python `mcap` and `mcap-ros2-support` packages and decode
every message of every ros2msg channel. Prints one JSON object: messages decoded per
topic, schema per topic, channel metadata, the profile, and a few decoded fields for the caller to check.

Usage: python read_mcap.py FILE
"""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main(path):
    counts = {}
    schemas = {}
    channel_metadata = {}
    first = {}
    last_log = {}
    monotonic = True
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        profile = reader.get_header().profile
        for schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=False):
            if schema.encoding != "ros2msg" or channel.message_encoding != "cdr":
                raise SystemExit(f"{channel.topic}: not ros2msg/cdr")
            t = channel.topic
            counts[t] = counts.get(t, 0) + 1
            schemas[t] = schema.name
            if channel.metadata:
                channel_metadata[t] = dict(channel.metadata)
            if last_log.get(t, 0) > message.log_time:
                monotonic = False
            last_log[t] = message.log_time
            if t not in first:
                first[t] = describe(schema.name, ros)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    print(json.dumps({
        "profile": profile,
        "counts": counts,
        "schemas": schemas,
        "channel_metadata": channel_metadata,
        "first": first,
        "monotonic_per_topic": monotonic,
        "scenario_in_metadata": "toml" in metadata.get("scenario", {}),
    }))


def describe(name, m):
    """A few fields of a decoded message, by type."""
    if name == "geometry_msgs/PoseStamped":
        p = m.pose.position
        return {"x": p.x, "y": p.y, "frame": m.header.frame_id,
                "stamp": m.header.stamp.sec + m.header.stamp.nanosec * 1e-9}
    if name == "geometry_msgs/TwistStamped":
        return {"frame": m.header.frame_id, "v": m.twist.linear.x}
    if name == "nav_msgs/Path":
        return {"poses": len(m.poses)}
    if name == "nav_msgs/Odometry":
        return {"child": m.child_frame_id, "v": m.twist.twist.linear.x}
    if name == "tf2_msgs/TFMessage":
        return {"child": m.transforms[0].child_frame_id}
    if name == "ispace_msgs/Packet":
        return {"direction": m.direction, "delay": m.delay}
    return {}


if __name__ == "__main__":
    main(sys.argv[1])
