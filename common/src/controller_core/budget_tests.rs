//! Bounded work per session and per source: the handling budget ([`Limits::cpu_budget`],
//! billed by the caller), the sessions of a source and its rate outside them.

use super::{ControllerCore, Limits};
use crate::path::Path;
use proto::wire::{self, Packet};

fn sample(plant_id: u32, k: u64) -> Vec<u8> {
    let mut b = Vec::new();
    wire::encode(
        &Packet::Sensor(wire::samples::moving(plant_id, k, 0.05)),
        &mut b,
    );
    b
}

fn controller(max_sessions: usize, limits: Limits) -> ControllerCore<u32> {
    let path = Path::builtin("turn90").unwrap();
    let mut cfg = crate::fixtures::controller(&path, "gsm").config().clone();
    cfg.max_sessions = max_sessions;
    cfg.limits = limits;
    let mut c = ControllerCore::new(cfg);
    // Addresses 256 s + port: source s.
    c.set_source_of(|a| a / 256);
    c
}

fn replies(c: &mut ControllerCore<u32>) -> usize {
    std::iter::from_fn(|| c.poll_transmit()).count()
}

/// A session billed 10 ms a decision at 1,000 samples a second gets what 0.25 s a second
/// pays for; a plant billed 0.1 ms at 100 samples a second beside it gets every sample
/// answered; the same flood never billed (the simulator) is answered whole.
#[test]
fn a_session_over_its_budget_is_answered_at_the_rate_it_pays_for() {
    let mut c = controller(16, Limits::default());
    let (mut heavy, mut light) = (0, 0);
    for ms in 1..=2000u64 {
        let now = ms as f64 * 1e-3;
        c.handle_datagram(now, 256, &sample(1, ms));
        c.charge(0.010);
        heavy += replies(&mut c);
        if ms % 10 == 0 {
            c.handle_datagram(now, 512, &sample(2, ms / 10));
            c.charge(0.0001);
            light += replies(&mut c);
        }
    }
    // 0.25 s at first, 0.25 s a second for 2 s: 75 decisions of 10 ms (one more may start
    // on what is left).
    assert!((74..=77).contains(&heavy), "{heavy} heavy samples answered");
    assert_eq!(light, 200, "the light plant lost samples");
    assert_eq!(c.counters().drops.get("cpu_budget"), 2000 - heavy as u64);

    let mut free = controller(16, Limits::default());
    for ms in 1..=2000u64 {
        free.handle_datagram(ms as f64 * 1e-3, 256, &sample(1, ms));
    }
    assert_eq!(replies(&mut free), 2000);
    assert_eq!(free.counters().drops.total(), 0);
}

/// A drop is billed to nobody: only the session of the sample decided pays.
#[test]
fn only_a_decided_sample_is_billed() {
    let mut c = controller(16, Limits::default());
    c.handle_datagram(0.001, 256, &sample(1, 1));
    c.handle_datagram(0.002, 256, b"garbage");
    c.charge(10.0);
    c.handle_datagram(0.003, 256, &sample(1, 2));
    assert_eq!(replies(&mut c), 2);
    assert_eq!(c.counters().drops.get("cpu_budget"), 0);
}

/// One source's many addresses hold at most the cap; another source still gets in.
#[test]
fn a_source_holds_at_most_its_share_of_sessions() {
    let limits = Limits {
        max_sessions_per_source: 4,
        ..Limits::default()
    };
    let mut c = controller(64, limits);
    for port in 0..10u32 {
        c.handle_datagram(0.001, 256 + port, &sample(port, 1));
    }
    assert_eq!(c.sessions(), 4);
    assert_eq!(c.counters().drops.get("source_session_cap"), 6);
    c.handle_datagram(0.002, 512, &sample(1, 1));
    assert_eq!(c.sessions(), 5);
    // A session of the capped source is still served.
    c.handle_datagram(0.003, 256, &sample(0, 2));
    assert_eq!(replies(&mut c), 6);
}

/// New plant ids from one source at most at its rate; a session's own samples from the
/// same source are not counted against it.
#[test]
fn a_source_opens_sessions_at_most_at_its_rate() {
    let limits = Limits {
        source_rate: 100.0,
        ..Limits::default()
    };
    let mut c = controller(4096, limits);
    c.handle_datagram(0.0, 300, &sample(7, 1));
    assert_eq!(replies(&mut c), 1);
    let mut own = 0;
    for k in 0..2000u32 {
        c.handle_datagram(0.0, 256 + k % 40, &sample(1000 + k, 1));
        if k % 20 == 0 {
            c.handle_datagram(0.0, 300, &sample(7, 2 + u64::from(k / 20)));
            own += 1;
        }
    }
    // The plant's first sample took one of the 100.
    assert_eq!(c.counters().drops.get("source_rate"), 2000 - 99);
    assert_eq!(c.sessions(), 100);
    assert_eq!(replies(&mut c), 99 + own);
    // A second later, another 100.
    for k in 0..200u32 {
        c.handle_datagram(1.0, 256, &sample(5000 + k, 1));
    }
    assert_eq!(c.sessions(), 200);
}

/// In a full table, one source's many addresses are one source: a plant of another source
/// displaces one of theirs.
#[test]
fn displacement_counts_a_source_across_its_addresses() {
    let mut c = controller(16, Limits::default());
    for port in 0..16u32 {
        c.handle_datagram(0.001, 256 + port, &sample(1, 1));
    }
    assert_eq!(c.sessions(), 16);
    c.handle_datagram(0.002, 512, &sample(1, 1));
    assert_eq!(c.counters().sessions_displaced, 1);
    assert_eq!(replies(&mut c), 17);
}

/// A decision is polled once, after the datagram it answers; a datagram without a reply
/// (garbage, a stale copy) leaves none behind, not even the previous one.
#[test]
fn a_decision_is_polled_once_and_only_for_a_reply() {
    let mut c = controller(16, Limits::default());
    c.handle_datagram(0.001, 256, &sample(1, 1));
    let d = c.poll_decision().expect("the sample was answered");
    assert_eq!((d.plant_id, d.sample_seq), (1, 1));
    assert!(c.poll_decision().is_none(), "taken once");
    c.handle_datagram(0.002, 256, &sample(1, 2));
    c.handle_datagram(0.003, 256, b"garbage");
    assert!(
        c.poll_decision().is_none(),
        "the garbage's, not the sample's before it"
    );
    c.handle_datagram(0.004, 256, &sample(1, 2));
    assert!(c.poll_decision().is_none(), "a stale copy is not answered");
    assert_eq!(replies(&mut c), 2);
}
