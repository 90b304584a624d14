//! Bounded work per datagram: a reported RTT beyond [`super::RTT_CEILING`] is taken at it.

use super::{ControllerCore, RTT_CEILING};
use crate::path::Path;
use proto::wire::{self, Packet};

fn sample(k: u64, rtt: f64) -> Vec<u8> {
    let mut b = Vec::new();
    wire::encode(&Packet::Sensor(wire::samples::moving(1, k, rtt)), &mut b);
    b
}

/// Every middleware decides on a 3,600 s report exactly as on one at the ceiling.
#[test]
fn a_huge_reported_rtt_is_taken_at_the_ceiling() {
    let path = Path::builtin("turn90").unwrap();
    for kind in crate::middleware::MiddlewareKind::all() {
        let name = serde_json::to_value(kind).unwrap();
        let name = name.as_str().unwrap();
        let mut runs = Vec::new();
        for rtt in [3600.0, RTT_CEILING] {
            let mut c: ControllerCore<u32> = crate::fixtures::controller(&path, name);
            let mut d = Vec::new();
            for k in 1..=20 {
                c.handle_datagram(k as f64 * 0.01, 0, &sample(k, rtt));
                d.push(c.poll_decision().map(|d| (d.tau_hat, d.cmd)));
            }
            runs.push(d);
        }
        assert_eq!(runs[0], runs[1], "{name}");
    }
}

fn first_sample(plant_id: u32) -> Vec<u8> {
    let mut s = proto::wire::decode(&sample(1, 0.0)).unwrap();
    if let Packet::Sensor(p) = &mut s {
        p.header.plant_id = plant_id;
    }
    let mut b = Vec::new();
    wire::encode(&s, &mut b);
    b
}

/// One source's 10,000 plant ids fill the table, then cannot keep another source's plant
/// out, nor push it out afterwards.
#[test]
fn many_plant_ids_of_one_source_do_not_keep_another_out() {
    let path = Path::builtin("turn90").unwrap();
    let mut c: ControllerCore<u32> = crate::fixtures::controller(&path, "gsm");
    for id in 0..10_000 {
        c.handle_datagram(0.0, 7, &first_sample(id));
    }
    assert_eq!(c.sessions(), 16);
    // A second of the source's rate outside sessions (1,000) reaches the table.
    assert_eq!(c.counters().drops.get("source_rate"), 9_000);
    assert_eq!(c.counters().drops.get("session_table_full"), 1_000 - 16);
    while c.poll_transmit().is_some() {}
    // The plant at another address gets a session, displacing one of the flood's.
    for k in 1..=50 {
        c.handle_datagram(k as f64 * 0.01, 9, &sample(k, 0.05));
        for id in 20_000..20_020 {
            c.handle_datagram(k as f64 * 0.01, 7, &first_sample(id));
        }
    }
    let to_plant = std::iter::from_fn(|| c.poll_transmit())
        .filter(|(to, _)| *to == 9)
        .count();
    assert_eq!(to_plant, 50);
    assert_eq!(c.counters().sessions_displaced, 1);
}
