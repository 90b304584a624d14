//! Hostile input over real UDP: while a loop runs (controller, netem-proxy and
//! plant as OS processes), three attacker threads each send 100,000 random and truncated
//! datagrams, one at each process's port. The run completes, no process crashes, and each
//! counts what it dropped.

use ispace_integration::{controller, free_addr, proxy, read_json, run_plant, scratch};
use proto::geom::Command;
use proto::wire::{self, ControlPacket, Header, Packet, SensorPacket};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

const PER_TARGET: u64 = 100_000;

fn valid(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let h = Header {
        plant_id: 1,
        epoch: rng.gen(),
        seq: rng.gen_range(1..1000),
        send_time_ns: 1,
    };
    let p = if rng.gen_bool(0.5) {
        Packet::Sensor(SensorPacket {
            header: h,
            sample_seq: rng.gen_range(1..1000),
            sample_time_ns: 1,
            ..ispace_integration::fixtures::sensor_at_rest(1, 0, 1)
        })
    } else {
        Packet::Control(ControlPacket {
            header: h,
            echo_sample_seq: 1,
            echo_sample_time_ns: 1,
            cmd: Command::new(1.0, 1.0),
            ctrl_recv_ns: 1,
            ctrl_send_ns: 1,
            flags: 0,
        })
    };
    let mut b = Vec::new();
    wire::encode(&p, &mut b);
    b
}

/// Send `PER_TARGET` hostile datagrams to `to`, paced at about 25,000 per second.
fn flood(to: SocketAddr, seed: u64) -> u64 {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sent = 0;
    let mut buf = [0u8; 1500];
    for i in 0..PER_TARGET {
        let b: Vec<u8> = match i % 3 {
            0 => {
                let n = rng.gen_range(0..buf.len());
                rng.fill(&mut buf[..n]);
                buf[..n].to_vec()
            }
            1 => {
                let mut v = valid(&mut rng);
                v.truncate(rng.gen_range(0..v.len()));
                v
            }
            _ => {
                // Valid header, garbage after it (NaNs, absurd numbers, bad lengths).
                let mut v = valid(&mut rng);
                let j = rng.gen_range(34..v.len());
                rng.fill(&mut v[j..]);
                v
            }
        };
        if s.send_to(&b, to).is_ok() {
            sent += 1;
        }
        if i % 250 == 0 {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    sent
}

#[test]
fn flooding_every_process_does_not_stop_the_run() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_flood");
    let ctrl_json = dir.join("controller.json");
    let proxy_json = dir.join("proxy.json");
    let plant_json = dir.join("plant.json");
    let (mut ctrl, ctrl_addr) = controller(
        "127.0.0.1:0",
        &[
            "--path",
            "turn90",
            "--report-json",
            &ctrl_json.display().to_string(),
        ],
    );
    let (mut proxy, proxy_addr) = proxy(
        "127.0.0.1:0",
        &ctrl_addr.to_string(),
        &[
            "--rtt",
            "const:0.1",
            "--report-json",
            &proxy_json.display().to_string(),
        ],
    );
    let plant_addr = free_addr();
    let floods: Vec<_> = [(plant_addr, 1), (ctrl_addr, 2), (proxy_addr, 3)]
        .into_iter()
        .map(|(a, seed)| {
            std::thread::spawn(move || {
                // Let the plant bind first.
                std::thread::sleep(Duration::from_millis(300));
                flood(a, seed)
            })
        })
        .collect();
    let out = run_plant(
        &proxy_addr.to_string(),
        &plant_addr.to_string(),
        &[
            "--path",
            "turn90",
            "--max-time",
            "60",
            "--summary-json",
            &plant_json.display().to_string(),
        ],
    );
    let sent: Vec<u64> = floods.into_iter().map(|h| h.join().unwrap()).collect();
    proxy.terminate();
    ctrl.terminate();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let plant = read_json(&plant_json);
    let c = read_json(&ctrl_json);
    let p = read_json(&proxy_json);
    assert_eq!(plant["reached_goal"], true, "{plant}");
    assert!(sent.iter().all(|&n| n == PER_TARGET), "{sent:?}");
    let plant_drops = plant["drops"]["wrong_source"].as_u64().unwrap_or(0);
    let ctrl_drops: u64 = c["counters"]["drops"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    let proxy_in = p["up"]["received"].as_u64().unwrap();
    // The plant's run lasted only part of its flood; the kernel may drop some datagrams
    // under the burst (socket buffer full) before any process sees them.
    assert!(plant_drops > 10_000, "plant counted {plant_drops}");
    // The controller decodes both its own flood and the proxy's forwarded one.
    assert!(
        ctrl_drops > PER_TARGET,
        "controller counted {ctrl_drops}: {c}"
    );
    assert!(proxy_in > PER_TARGET / 2, "proxy received {proxy_in}");
    println!(
        "flood: plant dropped {plant_drops} (wrong_source); controller dropped {ctrl_drops} {}; proxy received {proxy_in}, forwarded {}, dropped {}",
        c["counters"]["drops"], p["up"]["forwarded"], p["up"]["dropped"]
    );
}
