//! The ROS 2 edge (docs/ROS2.md): a node on a DDS domain (`ros2-client` over RustDDS, no
//! ROS installation), the topics of a mobile base (`cmd_vel`, `odom`, `tf`) with their QoS,
//! and a listener thread that hands each message over with its arrival instant. The plant's
//! ROS 2 bridge and `ispace robot --ros2` share it, so both ends speak the same names,
//! types and QoS.
//!
//! QoS: the command topic is published reliable, volatile, keep-last 1 (a reliable writer
//! matches both reliable and best-effort readers) and read the same way; odometry and TF
//! are published reliable, keep-last 1, and odometry is read best effort, keep-last 1
//! (a best-effort reader matches any writer; only the newest reading matters).

pub mod msgs;

use clap::Args;
use msgs::{Header, Odometry, TfMessage, Twist, TwistStamped};
use proto::geom::Command;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History, QosProfile, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, Subscription,
};
use std::net::{IpAddr, Ipv4Addr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The ROS 2 endpoint's flags (the plant's bridge and `ispace robot --ros2`).
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "ROS 2")]
pub struct Ros2Args {
    /// DDS domain (ROS_DOMAIN_ID).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=232))]
    pub ros_domain_id: u16,
    /// Namespace of the node and of its relative topics (e.g. /tb3_0).
    #[arg(long, default_value = "/")]
    pub namespace: String,
    /// Odometry topic (nav_msgs/Odometry), relative to the namespace unless absolute.
    #[arg(long, default_value = "odom")]
    pub odom_topic: String,
    /// Velocity command topic, relative to the namespace unless absolute.
    #[arg(long, default_value = "cmd_vel")]
    pub cmd_topic: String,
    /// Commands as geometry_msgs/TwistStamped (as Jazzy's Nav2 sends them) instead of
    /// geometry_msgs/Twist.
    #[arg(long)]
    pub cmd_stamped: bool,
    /// Which peers discover the node (as ROS 2's ROS_AUTOMATIC_DISCOVERY_RANGE): `subnet`
    /// every interface's, `localhost` only this host's (the loopback interface alone joins
    /// multicast and is advertised; docs/ROS2.md says what that does not stop).
    #[arg(long, value_enum, default_value_t = DiscoveryRange::Subnet)]
    pub ros_discovery_range: DiscoveryRange,
    /// SROS2 enclave: a folder of DDS-Security files under ROS 2's names
    /// (identity_ca.cert.pem, cert.pem, key.pem unencrypted, permissions_ca.cert.pem,
    /// governance.p7s, permissions.p7s). Needs a build with the `security` feature
    /// (`--features ros2/security`; docs/ROS2.md says what it covers).
    #[arg(long, value_name = "DIR")]
    pub ros_security_enclave: Option<std::path::PathBuf>,
}

/// The files of an SROS2 enclave, under the names RustDDS reads
/// (`DomainParticipantSecurityConfigFiles::with_ros_default_names`).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// Which DDS peers discover the node (docs/ROS2.md, "Threats on the DDS domain").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum DiscoveryRange {
    /// Every interface: peers on the host's networks (ROS 2's default, `SUBNET`).
    #[default]
    Subnet,
    /// The loopback interface only (ROS 2's `LOCALHOST`): RustDDS joins multicast, sends
    /// discovery and advertises its locators on 127.0.0.1 alone, so a participant on
    /// another host neither discovers the node nor learns an address to reach it.
    Localhost,
}

impl Ros2Args {
    /// The namespace as a node's: absolute, without a trailing slash (`/` for none).
    pub fn node_namespace(&self) -> String {
        let ns = self.namespace.trim_matches('/');
        format!("/{ns}")
    }

    /// Check the names: one error line naming the flag (exit 2).
    pub fn validate(&self) -> anyhow::Result<()> {
        let bad = |flag: &str, v: &str, e: &dyn std::fmt::Debug| {
            shell::exit::config_err(format!("{flag} {v}"), format!("not a ROS 2 name ({e:?})"))
        };
        NodeName::new(&self.node_namespace(), "ispace")
            .map_err(|e| bad("--namespace", &self.namespace, &e))?;
        for (flag, v) in [
            ("--odom-topic", &self.odom_topic),
            ("--cmd-topic", &self.cmd_topic),
        ] {
            Name::parse(&absolute(&self.namespace, v)).map_err(|e| bad(flag, v, &e))?;
        }
        if let Some(dir) = &self.ros_security_enclave {
            let flag = format!("--ros-security-enclave {}", dir.display());
            if !cfg!(feature = "security") {
                return Err(shell::exit::config_err(
                    flag,
                    "this build has no DDS-Security (build with --features ros2/security)",
                ));
            }
            for f in ENCLAVE_FILES {
                if !dir.join(f).is_file() {
                    return Err(shell::exit::config_err(&flag, format!("no file {f} in it")));
                }
            }
        }
        Ok(())
    }
}

/// The absolute name of topic `name` in namespace `ns` (`odom` in `/` is `/odom`, in
/// `/tb3_0` it is `/tb3_0/odom`; an absolute `name` stays), so that the DDS topic is
/// `rt/odom` or `rt/tb3_0/odom` as ROS 2 names it.
pub fn absolute(ns: &str, name: &str) -> String {
    if name.starts_with('/') {
        return name.to_string();
    }
    let ns = ns.trim_end_matches('/');
    if ns.is_empty() {
        format!("/{name}")
    } else if ns.starts_with('/') {
        format!("{ns}/{name}")
    } else {
        format!("/{ns}/{name}")
    }
}

/// A ROS 2 failure: one line naming what failed.
#[derive(Debug, thiserror::Error)]
#[error("ROS 2: {0}")]
pub struct Ros2Error(pub String);

fn err(what: &str, e: impl std::fmt::Debug) -> Ros2Error {
    Ros2Error(format!("{what}: {e:?}"))
}

/// Commands: reliable, volatile, the newest one.
pub const CMD_QOS: QosProfile = QosProfile::publisher_default()
    .reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 1 });
/// Odometry and TF as published: reliable, volatile, the newest one.
pub const STATE_QOS: QosProfile = CMD_QOS;
/// Odometry as read: best effort (matches a reliable or a best-effort writer), the newest.
pub const ODOM_READ_QOS: QosProfile = QosProfile::subscription_default()
    .reliability_best_effort()
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 1 });

/// The participant with RustDDS's builtin DDS-Security plugins (authentication, access
/// control, cryptography) configured from the enclave, if one is given.
#[cfg(feature = "security")]
fn secured(
    p: DomainParticipantBuilder,
    args: &Ros2Args,
) -> Result<DomainParticipantBuilder, Ros2Error> {
    use ros2_client::dds::rustdds::DomainParticipantSecurityConfigFiles as Files;
    Ok(match &args.ros_security_enclave {
        // RustDDS takes no password-encrypted identity key (SROS2's keys have none).
        Some(dir) => p.builtin_security(Files::with_ros_default_names(dir, String::new())),
        None => p,
    })
}

#[cfg(not(feature = "security"))]
fn secured(
    p: DomainParticipantBuilder,
    args: &Ros2Args,
) -> Result<DomainParticipantBuilder, Ros2Error> {
    match &args.ros_security_enclave {
        Some(_) => Err(Ros2Error(
            "this build has no DDS-Security (build with --features ros2/security)".into(),
        )),
        None => Ok(p),
    }
}

/// A node on the domain and namespace of `args`, named `name`.
pub struct Ros2Node {
    node: Node,
    args: Ros2Args,
    // Dropped last: the node's participant.
    _context: Context,
}

impl Ros2Node {
    pub fn new(args: &Ros2Args, name: &str) -> Result<Self, Ros2Error> {
        let participant = DomainParticipantBuilder::new(args.ros_domain_id);
        let participant = match args.ros_discovery_range {
            DiscoveryRange::Subnet => participant,
            DiscoveryRange::Localhost => {
                participant.with_only_networks([IpAddr::from(Ipv4Addr::LOCALHOST)])
            }
        };
        let participant = secured(participant, args)?
            .build()
            .map_err(|e| err("creating the DDS participant", e))?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| err("creating the DDS participant", e))?;
        let node_name = NodeName::new(&args.node_namespace(), name)
            .map_err(|e| err(&format!("--namespace {}", args.namespace), e))?;
        let node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| err("creating the node", e))?;
        Ok(Ros2Node {
            node,
            args: args.clone(),
            _context: context,
        })
    }

    fn topic(
        &mut self,
        name: &str,
        pkg: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, Ros2Error> {
        let full = absolute(&self.args.namespace, name);
        let n = Name::parse(&full).map_err(|e| err(&format!("topic {full}"), e))?;
        self.node
            .create_topic(&n, MessageTypeName::new(pkg, ty), qos)
            .map_err(|e| err(&format!("topic {name}"), e))
    }

    fn publisher<M: serde::Serialize>(
        &mut self,
        name: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Result<Publisher<M>, Ros2Error> {
        let t = self.topic(name, pkg, ty, &qos)?;
        self.node
            .create_publisher(&t, Some(qos))
            .map_err(|e| err(&format!("publisher {name}"), e))
    }

    fn subscription<M: 'static>(
        &mut self,
        name: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Result<Subscription<M>, Ros2Error> {
        let t = self.topic(name, pkg, ty, &qos)?;
        self.node
            .create_subscription(&t, Some(qos))
            .map_err(|e| err(&format!("subscription {name}"), e))
    }

    /// The type of velocity commands: `TwistStamped` with `--cmd-stamped`, else `Twist`.
    fn cmd_type(&self) -> &'static str {
        if self.args.cmd_stamped {
            "TwistStamped"
        } else {
            "Twist"
        }
    }

    /// The publisher of velocity commands (`--cmd-topic`, `--cmd-stamped`).
    pub fn cmd_publisher(&mut self) -> Result<CmdPublisher, Ros2Error> {
        let (name, ty) = (self.args.cmd_topic.clone(), self.cmd_type());
        let pkg = "geometry_msgs";
        Ok(match self.args.cmd_stamped {
            true => CmdPublisher::Stamped(self.publisher(&name, pkg, ty, CMD_QOS)?),
            false => CmdPublisher::Plain(self.publisher(&name, pkg, ty, CMD_QOS)?),
        })
    }

    /// The subscription to velocity commands (`--cmd-topic`, `--cmd-stamped`).
    pub fn cmd_subscription(&mut self) -> Result<CmdSubscription, Ros2Error> {
        let (name, ty) = (self.args.cmd_topic.clone(), self.cmd_type());
        let pkg = "geometry_msgs";
        Ok(match self.args.cmd_stamped {
            true => CmdSubscription::Stamped(self.subscription(&name, pkg, ty, CMD_QOS)?),
            false => CmdSubscription::Plain(self.subscription(&name, pkg, ty, CMD_QOS)?),
        })
    }

    /// The odometry publisher (`--odom-topic`).
    pub fn odom_publisher(&mut self) -> Result<Publisher<Odometry>, Ros2Error> {
        let name = self.args.odom_topic.clone();
        self.publisher(&name, "nav_msgs", "Odometry", STATE_QOS)
    }

    /// The odometry subscription (`--odom-topic`).
    pub fn odom_subscription(&mut self) -> Result<Subscription<Odometry>, Ros2Error> {
        let name = self.args.odom_topic.clone();
        self.subscription(&name, "nav_msgs", "Odometry", ODOM_READ_QOS)
    }

    /// The TF publisher (`tf`, in the node's namespace).
    pub fn tf_publisher(&mut self) -> Result<Publisher<TfMessage>, Ros2Error> {
        self.publisher("tf", "tf2_msgs", "TFMessage", STATE_QOS)
    }
}

/// Publishes a velocity command as `Twist` or `TwistStamped`.
pub enum CmdPublisher {
    Plain(Publisher<Twist>),
    Stamped(Publisher<TwistStamped>),
}

impl CmdPublisher {
    /// Publish `cmd` (a non-finite one as the zero twist), stamped now if stamped.
    pub fn publish(&self, cmd: Command) -> Result<(), Ros2Error> {
        let twist = Twist::from_command(cmd);
        match self {
            CmdPublisher::Plain(p) => p.publish(twist).map_err(|e| err("publishing", e)),
            CmdPublisher::Stamped(p) => p
                .publish(TwistStamped {
                    header: Header {
                        stamp: msgs::stamp_now(),
                        frame_id: msgs::BASE_FRAME.into(),
                    },
                    twist,
                })
                .map_err(|e| err("publishing", e)),
        }
    }
}

/// Velocity commands as `Twist` or `TwistStamped`.
pub enum CmdSubscription {
    Plain(Subscription<Twist>),
    Stamped(Subscription<TwistStamped>),
}

/// A thread that hands every message of a subscription to `f` as it arrives, until dropped
/// (then the thread is joined).
pub struct Listener {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Listener {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// How long the listener waits for data before it looks at its stop flag.
const LISTEN_POLL: Duration = Duration::from_millis(50);

impl Listener {
    /// Listen to `sub`, calling `f` with each message (in arrival order) and how long DDS
    /// took to deliver it (from its writer's source time stamp to now, on the realtime
    /// clock; `None` without a stamp); a message that does not decode is counted by
    /// `on_error` and skipped.
    pub fn spawn<M, F, E>(name: &str, mut sub: Subscription<M>, mut f: F, mut on_error: E) -> Self
    where
        M: serde::de::DeserializeOwned + Send + 'static,
        F: FnMut(M, Option<f64>) + Send + 'static,
        E: FnMut() + Send + 'static,
    {
        use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let Ok(mut poll) = Poll::new() else { return };
                if poll
                    .registry()
                    .register(&mut sub, Token(0), Interest::READABLE)
                    .is_err()
                {
                    return;
                }
                let mut events = Events::with_capacity(4);
                while !flag.load(Ordering::Relaxed) {
                    let _ = poll.poll(&mut events, Some(LISTEN_POLL));
                    // Edge-triggered: read until nothing is left.
                    loop {
                        match sub.take() {
                            Ok(Some((m, info))) => {
                                let delivery = info.source_timestamp().map(|t| {
                                    (shell::mmsg::realtime_ns() - t.to_nanos() as i128) as f64
                                        * 1e-9
                                });
                                f(m, delivery)
                            }
                            Ok(None) => break,
                            Err(_) => {
                                on_error();
                                break;
                            }
                        }
                    }
                }
            })
            .expect("spawning a thread");
        Listener {
            stop,
            thread: Some(thread),
        }
    }
}

impl CmdSubscription {
    /// Listen for commands, handing each planar command to `f` as it arrives.
    pub fn listen(
        self,
        f: impl FnMut(Command) + Send + 'static,
        on_error: impl FnMut() + Send + 'static,
    ) -> Listener {
        let mut f = f;
        match self {
            CmdSubscription::Plain(s) => {
                Listener::spawn("cmd_vel", s, move |t: Twist, _| f(t.command()), on_error)
            }
            CmdSubscription::Stamped(s) => Listener::spawn(
                "cmd_vel",
                s,
                move |t: TwistStamped, _| f(t.twist.command()),
                on_error,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::absolute;

    #[test]
    fn topics_are_named_as_ros_2_names_them() {
        assert_eq!(absolute("/", "odom"), "/odom");
        assert_eq!(absolute("", "cmd_vel"), "/cmd_vel");
        assert_eq!(absolute("/tb3_0", "odom"), "/tb3_0/odom");
        assert_eq!(absolute("tb3_0/", "odom"), "/tb3_0/odom");
        assert_eq!(absolute("/tb3_0", "/tf"), "/tf");
    }
}
