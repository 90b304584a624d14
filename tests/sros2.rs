//! DDS-Security with real enclaves (`cargo test --release -p ispace-integration
//! --features security --test sros2`): certificates and signed documents made by
//! `scripts/sros2-enclave.sh` with the openssl CLI; every node on loopback
//! (`--ros-discovery-range localhost`), on a domain of its own, inside a network namespace
//! the test makes and its thread enters (root; without root it says SKIPPED, and under CI
//! that is a failure), so no discovery datagram reaches the machine's real interfaces.
#![cfg(feature = "security")]

use clap::Parser;
use ispace_integration::netns::{self, NetNs};
use ispace_integration::skip_or_fail;
use proto::geom::Command;
use ros2::{Ros2Args, Ros2Node};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    ros: Ros2Args,
}

fn args(domain: &str, enclave: Option<&Path>) -> Ros2Args {
    let mut v = vec![
        "t",
        "--ros-domain-id",
        domain,
        "--ros-discovery-range",
        "localhost",
    ];
    let e = enclave.map(|p| p.display().to_string());
    if let Some(e) = &e {
        v.extend(["--ros-security-enclave", e]);
    }
    let a = Cli::parse_from(v).ros;
    a.validate().expect("valid flags");
    a
}

fn enclaves(names: &[&str]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sros2-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/sros2-enclave.sh");
    let st = std::process::Command::new("sh")
        .arg(script)
        .arg(&dir)
        .args(names)
        .stderr(std::process::Stdio::null())
        .status()
        .expect("running the openssl script");
    assert!(st.success(), "scripts/sros2-enclave.sh failed");
    dir
}

/// Linear speeds of the commands a node on `a` received.
fn listen(node: &mut Ros2Node) -> (Arc<Mutex<Vec<f64>>>, ros2::Listener) {
    let got = Arc::new(Mutex::new(Vec::new()));
    let g = got.clone();
    let l = node
        .cmd_subscription()
        .expect("subscription")
        .listen(move |c: Command| g.lock().unwrap().push(c.v), || {});
    (got, l)
}

#[test]
fn only_enclaved_nodes_exchange_commands() {
    if let Some(why) = netns::unavailable() {
        skip_or_fail(&why);
        return;
    }
    let ns = NetNs::new("sros2").expect("network namespace");
    ns.assert_interfaces(&["lo"]);
    ns.enter().expect("entering the namespace");
    let dir = enclaves(&["plant", "robot"]);
    let domain = "91";
    let mut robot = Ros2Node::new(&args(domain, Some(&dir.join("robot"))), "robot").unwrap();
    let mut outsider = Ros2Node::new(&args(domain, None), "outsider").unwrap();
    let mut plant = Ros2Node::new(&args(domain, Some(&dir.join("plant"))), "plant").unwrap();
    let (at_robot, _l1) = listen(&mut robot);
    let (at_outsider, _l2) = listen(&mut outsider);
    let secured = plant.cmd_publisher().unwrap();
    let plain = outsider.cmd_publisher().unwrap();
    // The enclaved plant sends 0.1, the outsider 0.9, every 20 ms for up to 20 s, until the
    // robot has 20 of the plant's; then 2 s more.
    let start = Instant::now();
    let mut until = None;
    while until.is_none_or(|t| Instant::now() < t) && start.elapsed() < Duration::from_secs(20) {
        let _ = secured.publish(Command::new(0.1, 0.0));
        let _ = plain.publish(Command::new(0.9, 0.0));
        std::thread::sleep(Duration::from_millis(20));
        let n = at_robot.lock().unwrap().len();
        if until.is_none() && n >= 20 {
            until = Some(Instant::now() + Duration::from_secs(2));
        }
    }
    let r = at_robot.lock().unwrap().clone();
    let o = at_outsider.lock().unwrap().clone();
    println!(
        "robot (enclave): {} commands, {} of the outsider's; outsider (no enclave): {} commands, {} of the plant's, after {:.1} s",
        r.len(),
        r.iter().filter(|v| **v > 0.5).count(),
        o.len(),
        o.iter().filter(|v| **v < 0.5).count(),
        start.elapsed().as_secs_f64()
    );
    assert!(
        r.len() >= 20,
        "the robot got {} of the plant's commands",
        r.len()
    );
    assert!(
        r.iter().all(|v| *v < 0.5),
        "the robot took the outsider's commands"
    );
    assert!(
        o.iter().all(|v| *v > 0.5),
        "the outsider read the plant's commands"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
