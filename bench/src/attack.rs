//! The keyed controller under the full-size replay attack: the plant's latest sealed
//! sample, captured by a relay, sent again from 10,000 loopback addresses (127.0.x.y) over
//! and over while the plant runs `turn90`; the plant's J and commands against the same run
//! without the attack (docs/RELIABILITY.md, "Under attack").

use crate::util::{self, Row};
use std::net::{SocketAddr, UdpSocket};
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const KEY: &str = "bench attack key: 0123456789abcdef0123456789abcdef\n";

fn plant(
    dir: &std::path::Path,
    name: &str,
    to: SocketAddr,
    key: &str,
) -> anyhow::Result<crate::attack_unkeyed::Figures> {
    crate::attack_unkeyed::plant(dir, name, to, &["--key-file", key])
}

/// A relay plant <-> controller keeping the latest sealed sensor datagram.
fn relay(
    ctrl: SocketAddr,
    stop: Arc<AtomicBool>,
    cap: Arc<Mutex<Vec<u8>>>,
) -> anyhow::Result<SocketAddr> {
    let front = UdpSocket::bind("127.0.0.1:0")?;
    let back = UdpSocket::bind("127.0.0.1:0")?;
    back.connect(ctrl)?;
    front.set_read_timeout(Some(Duration::from_millis(2)))?;
    back.set_read_timeout(Some(Duration::from_millis(2)))?;
    let addr = front.local_addr()?;
    std::thread::spawn(move || {
        let mut plant = None;
        let mut buf = [0u8; 2048];
        while !stop.load(Ordering::Relaxed) {
            if let Ok((n, from)) = front.recv_from(&mut buf) {
                plant = Some(from);
                if n > 5 && buf[5] == proto::wire::KIND_SENSOR {
                    if let Ok(mut c) = cap.lock() {
                        *c = buf[..n].to_vec();
                    }
                }
                let _ = back.send(&buf[..n]);
            }
            if let (Ok(n), Some(p)) = (back.recv(&mut buf), plant) {
                let _ = front.send_to(&buf[..n], p);
            }
        }
    });
    Ok(addr)
}

pub fn run(addresses: u32) -> anyhow::Result<Vec<Row>> {
    let dir = util::scratch("attack")?;
    let key = dir.join("k.key");
    std::fs::write(&key, KEY)?;
    std::fs::set_permissions(&key, std::os::unix::fs::PermissionsExt::from_mode(0o600))?;
    let k = key.display().to_string();
    let report = dir.join("controller.json");
    let mut cmd = Command::new(util::controller_bin());
    cmd.args([
        "--listen",
        "127.0.0.1:0",
        "--path",
        "turn90",
        "--key-file",
        &k,
    ])
    .arg("--report-json")
    .arg(&report);
    let mut server = util::spawn_server(cmd)?;
    let ctrl = server.addr;
    let base = plant(&dir, "base", ctrl, &k)?;
    let stop = Arc::new(AtomicBool::new(false));
    let cap = Arc::new(Mutex::new(Vec::new()));
    let front = relay(ctrl, stop.clone(), cap.clone())?;
    let sent = Arc::new(AtomicU64::new(0));
    let (flag, count) = (stop.clone(), sent.clone());
    let attacker = std::thread::spawn(move || {
        // One socket at a time, bound to the next of `addresses` loopback addresses.
        let mut i = 0u32;
        while !flag.load(Ordering::Relaxed) {
            let p = cap.lock().map(|c| c.clone()).unwrap_or_default();
            if p.is_empty() {
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            let a = 1 + i % addresses;
            let ip = format!("127.1.{}.{}:0", a / 250, 1 + a % 250);
            if let Ok(s) = UdpSocket::bind(&ip) {
                if s.send_to(&p, ctrl).is_ok() {
                    count.fetch_add(1, Ordering::Relaxed);
                }
            }
            i += 1;
        }
    });
    let attacked = plant(&dir, "attacked", front, &k);
    stop.store(true, Ordering::Relaxed);
    let _ = attacker.join();
    util::terminate(&mut server.child)?;
    let attacked = attacked?;
    let n = sent.load(Ordering::Relaxed);
    let r = util::read_json(&report)?;
    let c = &r["counters"];
    let opened = c["sessions_opened"].as_u64().unwrap_or(0);
    let replays = c["drops"]["replay"].as_u64().unwrap_or(0);
    let cookies = c["cookie_replies"].as_u64().unwrap_or(0);
    let resets = c["epoch_resets"].as_u64().unwrap_or(0);
    Ok(vec![crate::attack_unkeyed::j_row(
        &format!(
            "keyed plant J, a captured sample replayed from {addresses} addresses ({n} datagrams: {replays} dropped replay, {cookies} cookie replies in both runs; sessions: {opened} opened, {resets} new epoch"
        ),
        base,
        attacked,
        opened == 1 && resets == 1,
    )])
}
