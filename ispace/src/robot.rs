//! `ispace robot --ros2`: the simulated Ana2 as a ROS 2 robot (docs/ROS2.md). The model is
//! the plant's own simulated robot ([`SimulatedUgv`], docs/UGV.md), integrated on the wall
//! clock: each velocity command on `cmd_vel` takes effect the instant it arrives, and at
//! `--rate` the robot publishes `nav_msgs/Odometry` (`odom` -> `base_link`, the pose seen
//! through the iSpace camera with `--noise`) and the same transform on `tf` (REP 105).
//! It runs until SIGINT/SIGTERM or `--duration`.

use anyhow::Context;
use clap::Args;
use common::plant_core::{Robot, SimulatedUgv};
use common::ugv::CameraNoise;
use proto::geom::Command;
use ros2::msgs::{Odometry, TfMessage};
use ros2::{Ros2Args, Ros2Node};
use shell::cli::{PlantFlags, RunFlags, ScenarioArgs};
use shell::exit::config_err;
use shell::Clock;
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// `ispace robot`: the simulated robot behind a robot middleware.
#[derive(Args, Debug, Clone)]
pub struct RobotOptions {
    /// Serve the robot over ROS 2 (DDS): the transport of `ispace robot`.
    #[arg(long)]
    pub ros2: bool,
    /// Odometry and TF per second.
    #[arg(long, default_value_t = 50.0)]
    pub rate: f64,
    /// Stop after this long (s) [default: until SIGINT/SIGTERM].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Write every command received as CSV `t,v,omega` (t: Unix time of its arrival, s).
    #[arg(long)]
    pub cmd_log: Option<PathBuf>,
    /// Scenario file: the path (the robot starts at its start), the robot, the seed and
    /// the camera noise.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub run: RunFlags,
    #[command(flatten)]
    pub plant: PlantFlags,
    #[command(flatten)]
    pub ros: Ros2Args,
}

/// The robot and its clock, shared by the command listener and the publishing loop.
struct Shared {
    robot: SimulatedUgv,
    clock: Clock,
    log: Option<Box<dyn Write + Send>>,
}

impl Shared {
    /// Bring the model to now and return now.
    fn advance(&mut self) -> f64 {
        let now = self.clock.now();
        self.robot.advance_to(now);
        now
    }
}

/// Refuse a missing transport or a rate out of bounds.
fn check(o: &RobotOptions) -> anyhow::Result<()> {
    if !o.ros2 {
        return Err(config_err(
            "ispace robot",
            "name the transport: --ros2 (the only one)",
        ));
    }
    if !(o.rate.is_finite() && o.rate > 0.0 && o.rate <= 1000.0) {
        return Err(config_err(
            format!("--rate {}", o.rate),
            "expected 0 < rate <= 1000 per second",
        ));
    }
    Ok(())
}

/// The `--cmd-log` file, its header written.
fn open_cmd_log(o: &RobotOptions) -> anyhow::Result<Option<Box<dyn Write + Send>>> {
    let Some(p) = &o.cmd_log else {
        return Ok(None);
    };
    let mut f = std::io::BufWriter::new(
        shell::out::create(p).map_err(|e| config_err(format!("--cmd-log {}", p.display()), e))?,
    );
    writeln!(f, "t,v,omega")?;
    Ok(Some(Box::new(f)))
}

/// A command on `cmd_vel`: it lands now (the model is integrated to now under the old
/// one), logged with its Unix arrival time.
fn on_command(shared: &Mutex<Shared>, cmd: Command) {
    let mut s = shared.lock().unwrap_or_else(|e| e.into_inner());
    let now = s.advance();
    s.robot.set_command(now, cmd);
    if let Some(w) = s.log.as_mut() {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let _ = writeln!(w, "{unix:.6},{},{}", cmd.v, cmd.omega);
        let _ = w.flush();
    }
}

pub fn main(o: RobotOptions) -> anyhow::Result<()> {
    check(&o)?;
    o.ros.validate()?;
    let args = ScenarioArgs {
        scenario: o.scenario.clone(),
        run: o.run.clone(),
        plant: o.plant.clone(),
        ..ScenarioArgs::default()
    };
    let resolved = args.resolve_endpoint()?;
    let camera = resolved.noise_seed().map(CameraNoise::ispace);
    let robot = SimulatedUgv::new(resolved.robot.clone(), resolved.path.start_pose(), camera);
    let log = open_cmd_log(&o)?;

    let mut node = Ros2Node::new(&o.ros, "ispace_robot")?;
    let odom = node.odom_publisher()?;
    let tf = node.tf_publisher()?;
    let shared = Arc::new(Mutex::new(Shared {
        robot,
        clock: Clock::start(),
        log,
    }));
    let on_cmd = shared.clone();
    let listener = node.cmd_subscription()?.listen(
        move |cmd: Command| on_command(&on_cmd, cmd),
        || tracing::warn!("a command that does not decode"),
    );

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let period = 1.0 / o.rate;
    let clock = shared.lock().unwrap_or_else(|e| e.into_inner()).clock;
    tracing::info!(
        domain = o.ros.ros_domain_id,
        namespace = %o.ros.namespace,
        odom = %o.ros.odom_topic,
        cmd = %o.ros.cmd_topic,
        rate = o.rate,
        "ROS 2 robot started"
    );
    rt.block_on(async {
        let shutdown = shell::signal::shutdown();
        tokio::pin!(shutdown);
        let mut k: u64 = 0;
        loop {
            let (pose, vel) = {
                let mut s = shared.lock().unwrap_or_else(|e| e.into_inner());
                s.advance();
                (s.robot.measure(), s.robot.body_velocity())
            };
            let stamp = ros2::msgs::stamp_now();
            if let Err(e) = odom.publish(Odometry::planar(stamp, pose, vel)) {
                tracing::warn!("odometry: {e:?}");
            }
            if let Err(e) = tf.publish(TfMessage::odom_to_base(stamp, pose)) {
                tracing::warn!("tf: {e:?}");
            }
            k += 1;
            let next = k as f64 * period;
            if o.duration.is_some_and(|d| next > d) {
                break;
            }
            tokio::select! {
                _ = &mut shutdown => break,
                _ = tokio::time::sleep_until(clock.instant_at(next).into()) => {}
            }
        }
    });
    drop(listener);
    let s = shared.lock().unwrap_or_else(|e| e.into_inner());
    let p = s.robot.pose();
    tracing::info!(x = p.x, y = p.y, phi = p.phi, "ROS 2 robot stopped");
    Ok(())
}
