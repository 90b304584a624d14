//! DDS-Security with real enclaves (`cargo test --release -p ispace-ros2 --features
//! security --test sros2`): certificates and signed documents made by
//! `scripts/sros2-enclave.sh` with the openssl CLI; every node on loopback
//! (`--ros-discovery-range localhost`), on a domain of its own, inside a network namespace
//! the test makes (root; without root it says SKIPPED, and under CI that is a failure), so
//! no discovery datagram reaches the machine's real interfaces.
#![cfg(feature = "security")]

use clap::Parser;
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
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/sros2-enclave.sh");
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

/// `ip ARGS`, run from this thread (so inside its network namespace).
fn ip(args: &[&str]) -> Result<(), String> {
    let out = std::process::Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {args:?}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {args:?}: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Moves the calling thread into a fresh network namespace holding only its loopback (up,
/// multicast on, routed): the threads and processes it starts afterwards (every DDS
/// participant of the test) inherit it. The error says why not (not root, no `ip`).
fn a_network_namespace_of_its_own() -> Result<(), String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("network namespaces need root".into());
    }
    ip(&["-V"]).map_err(|_| "the `ip` tool (iproute2) is missing".to_string())?;
    // SAFETY: unshare only changes the calling thread's namespace; no memory is involved.
    if unsafe { libc::unshare(libc::CLONE_NEWNET) } != 0 {
        return Err(format!(
            "unshare(CLONE_NEWNET): {}",
            std::io::Error::last_os_error()
        ));
    }
    ip(&["link", "set", "lo", "up"])?;
    ip(&["link", "set", "lo", "multicast", "on"])?;
    ip(&["route", "add", "224.0.0.0/4", "dev", "lo"])?;
    let out = std::process::Command::new("ip")
        .args(["-o", "link"])
        .output()
        .map_err(|e| format!("ip -o link: {e}"))?;
    let links: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split(':').nth(1).map(|n| n.trim().to_string()))
        .collect();
    if links != ["lo"] {
        return Err(format!("the namespace has links {links:?}, not only lo"));
    }
    Ok(())
}

#[test]
fn only_enclaved_nodes_exchange_commands() {
    if let Err(why) = a_network_namespace_of_its_own() {
        if std::env::var_os("CI").is_some() {
            panic!("SKIP is a failure under CI: {why}");
        }
        eprintln!("SKIPPED (not run, not passed): {why}");
        return;
    }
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
