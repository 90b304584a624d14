//! Authentication over real UDP: with `--key-file` on plant and controller, a
//! man-in-the-middle between them (this test) forwards the genuine traffic but also
//! injects well-formed unauthenticated commands (matching the plant's latest sample, so
//! an unkeyed plant would apply them), modified authenticated commands and replays of
//! genuine ones. None is applied: the trajectory never shows the injected command, and the
//! plant counts each kind of rejection. A plant without a key bound to a non-loopback
//! address warns at start.

use ispace_integration::{controller, read_json, run_plant, scratch};
use proto::auth::AUTH_VERSION;
use proto::geom::Command;
use proto::wire::{self, ControlPacket, Header, Packet, PROTOCOL_VERSION};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

const EVIL_V: f64 = 0.777;
const EVIL_OMEGA: f64 = 3.25;

/// What an attacker reads from a sealed sensor packet (authenticity, not secrecy).
fn peek_sensor(b: &[u8]) -> Option<wire::SensorPacket> {
    let body = b.get(..b.len().checked_sub(proto::auth::TAG_LEN)?)?;
    let mut plain = body.to_vec();
    *plain.get_mut(4)? = PROTOCOL_VERSION;
    match wire::decode(&plain) {
        Ok(Packet::Sensor(s)) => Some(s),
        _ => None,
    }
}

fn evil_command(s: &wire::SensorPacket) -> Vec<u8> {
    let mut b = Vec::new();
    wire::encode(
        &Packet::Control(ControlPacket {
            header: Header {
                plant_id: s.header.plant_id,
                epoch: s.header.epoch,
                seq: u64::from(u32::MAX) + s.sample_seq,
                send_time_ns: 1,
            },
            echo_sample_seq: s.sample_seq,
            echo_sample_time_ns: s.sample_time_ns,
            cmd: Command::new(EVIL_V, EVIL_OMEGA),
            ctrl_recv_ns: 1,
            ctrl_send_ns: 1,
            flags: 0,
        }),
        &mut b,
    );
    b
}

#[test]
fn forged_modified_and_replayed_commands_are_never_applied() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_auth");
    let key = dir.join("k.key");
    std::fs::write(&key, "test key: 0123456789abcdef0123456789abcdef\n").unwrap();
    let key_s = key.display().to_string();
    let (mut ctrl, ctrl_addr) =
        controller("127.0.0.1:0", &["--key-file", &key_s, "--path", "turn90"]);

    // The relay: plant <-> relay <-> controller.
    let relay = UdpSocket::bind("127.0.0.1:0").unwrap();
    let relay_addr = relay.local_addr().unwrap();
    let upstream = UdpSocket::bind("127.0.0.1:0").unwrap();
    upstream.connect(ctrl_addr).unwrap();
    relay
        .set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    upstream
        .set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let injector = std::thread::spawn(move || {
        let mut plant: Option<SocketAddr> = None;
        let mut buf = [0u8; 512];
        let mut genuine: Vec<Vec<u8>> = Vec::new();
        let (mut forged, mut modified, mut replayed) = (0u64, 0u64, 0u64);
        while !stop2.load(Ordering::Relaxed) {
            if let Ok((n, from)) = relay.recv_from(&mut buf) {
                plant = Some(from);
                let b = &buf[..n];
                if let Some(s) = peek_sensor(b) {
                    // Beat the genuine reply with a plain command answering this sample.
                    let _ = relay.send_to(&evil_command(&s), from);
                    forged += 1;
                }
                let _ = upstream.send(b);
            }
            if let Ok(n) = upstream.recv(&mut buf) {
                let Some(p) = plant else { continue };
                let b = buf[..n].to_vec();
                assert_eq!(b[4], AUTH_VERSION);
                // A modified copy first (one bit of the command flipped), then the genuine
                // reply, then a replay of the previous genuine reply.
                let mut m = b.clone();
                m[50] ^= 0x10;
                let _ = relay.send_to(&m, p);
                modified += 1;
                let _ = relay.send_to(&b, p);
                let _ = relay.send_to(&b, p);
                replayed += 1;
                if let Some(old) = genuine.last() {
                    let _ = relay.send_to(old, p);
                    replayed += 1;
                }
                genuine.push(b);
            }
        }
        (forged, modified, replayed)
    });

    let summary = dir.join("plant.json");
    let csv = dir.join("trajectory.csv");
    let out = run_plant(
        &relay_addr.to_string(),
        "127.0.0.1:0",
        &[
            "--path",
            "turn90",
            "--key-file",
            &key_s,
            "--max-time",
            "40",
            "--summary-json",
            &summary.display().to_string(),
            "--csv",
            &csv.display().to_string(),
        ],
    );
    stop.store(true, Ordering::Relaxed);
    let (forged, modified, replayed) = injector.join().unwrap();
    ctrl.terminate();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = read_json(&summary);
    assert_eq!(s["reached_goal"], true, "{s}");
    let d = &s["drops"];
    let get = |k: &str| d[k].as_u64().unwrap_or(0);
    // Injected datagrams the plant had not read yet when it stopped: `least` of them, or
    // 1 % on a loaded host, whose scheduling can leave a few more in the socket's buffer.
    let unread = |sent: u64, least: u64| least.max(sent / 100);
    assert!(
        forged > 20 && get("unauthenticated") + unread(forged, 1) >= forged,
        "{forged} forged: {d}"
    );
    // Each kind was actually injected (measured: 463 forged, 463 modified, 925 replayed),
    // and each was counted (the last few may still be in the plant's socket at the end).
    assert!(
        modified > 20 && get("bad_tag") + unread(modified, 1) >= modified,
        "{modified} modified: {d}"
    );
    assert!(
        replayed > 20 && get("replay") + unread(replayed, 2) >= replayed,
        "{replayed} replayed: {d}"
    );
    // Never applied: no row of the trajectory holds the injected command.
    let text = std::fs::read_to_string(&csv).unwrap();
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        assert!(
            !((f[6] - EVIL_V).abs() < 1e-6 && (f[7] - EVIL_OMEGA).abs() < 1e-6),
            "injected command applied: {line}"
        );
    }
    println!(
        "auth: forged {forged}, modified {modified}, replayed {replayed}; plant drops {d}; applied {}",
        s["commands_applied"]
    );
}

#[test]
fn an_unkeyed_plant_on_a_non_loopback_address_warns() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_auth_warn");
    let out = run_plant(
        "127.0.0.1:9",
        "0.0.0.0:0",
        &[
            "--max-time",
            "0.1",
            "--summary-json",
            &dir.join("s.json").display().to_string(),
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no --key-file"), "{err}");
    let out = run_plant("127.0.0.1:9", "127.0.0.1:0", &["--max-time", "0.1"]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("no --key-file"));
}
