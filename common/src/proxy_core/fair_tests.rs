//! Fairness under flood: early eviction of never-replied flows from a full table, and the
//! per-flow share of the release queue.

use super::*;
use crate::rtt::{Dir, DropReason, Impairments};

fn fixed(up: f64) -> impl FnMut(Dir) -> Option<f64> {
    move |_| Some(up)
}

/// 1,024 sources of one datagram each, never answered, do not keep a plant out of the
/// table, and never push out the flow its controller answers.
#[test]
fn one_datagram_sources_cannot_hold_the_flow_table() {
    let cfg = ProxyCoreConfig {
        max_flows: 64,
        ..ProxyCoreConfig::default()
    };
    let mut c = ProxyCore::new(cfg, Impairments::none(), DelayFn(fixed(0.0)));
    // The plant: a flow its controller answers.
    c.handle_datagram(0.0, Origin::Client(0u32), b"sample");
    while c.poll_transmit(0.0).is_some() {}
    c.handle_datagram(0.001, Origin::Upstream(0), b"reply");
    while c.poll_transmit(0.001).is_some() {}
    for k in 1..=1024u32 {
        let t = 0.01 + k as f64 * 1e-5;
        c.handle_datagram(t, Origin::Client(k), b"7 bytes");
        while c.poll_transmit(t).is_some() {}
    }
    assert_eq!(c.drops(Dir::Up).get(DropReason::FlowTableFull), 0);
    assert!(c.flows().iter().any(|f| f.client == 0 && f.replied));
    // A second plant still gets a flow, and the first keeps its own.
    c.handle_datagram(0.5, Origin::Client(5000), b"sample");
    assert!(c.flows().iter().any(|f| f.client == 5000));
    assert!(c.flows().iter().any(|f| f.client == 0));
    let r = c.finish();
    assert_eq!(r.flows_early_evicted, 1024 + 1 - 63);
}

/// One flow flooding a 100-datagram queue with 1 s delays leaves room for another.
#[test]
fn one_flow_cannot_take_the_whole_release_queue() {
    let cfg = ProxyCoreConfig {
        queue: 100,
        ..ProxyCoreConfig::default()
    };
    let mut c = ProxyCore::new(cfg, Impairments::none(), DelayFn(fixed(1.0)));
    for k in 0..1000 {
        c.handle_datagram(k as f64 * 1e-4, Origin::Client(1u32), b"flood");
    }
    assert!(c.queued() < 100, "{} queued", c.queued());
    assert!(c.drops(Dir::Up).get(DropReason::FlowShare) > 900);
    c.handle_datagram(0.2, Origin::Client(2u32), b"plant");
    assert_eq!(c.drops(Dir::Up).get(DropReason::QueueFull), 0);
    let out: Vec<_> = std::iter::from_fn(|| c.poll_transmit(1.3)).collect();
    assert!(out.iter().any(|t| t.client == 2));
}

/// 1,024 flows from one attacker IP (one port each, never answered) hold at most the
/// source's cap, each new one in the place of the source's oldest; a plant at another
/// address keeps its flow and a new one still gets in. A source whose flows are all
/// answered gets no more than its cap: the rest is dropped as `source_flow_cap`.
#[test]
fn one_source_ip_cannot_fill_the_flow_table() {
    use std::net::SocketAddr;
    let cfg = ProxyCoreConfig {
        max_flows: 256,
        ..ProxyCoreConfig::default()
    };
    let mut c = ProxyCore::new(cfg, Impairments::none(), DelayFn(fixed(0.0)))
        .cap_per_source(source_of_addr, 64);
    let plant = SocketAddr::from(([127, 0, 0, 2], 4000));
    c.handle_datagram(0.0, Origin::Client(plant), b"sample");
    while c.poll_transmit(0.0).is_some() {}
    for port in 0..1024u16 {
        let t = 0.01 + f64::from(port) * 1e-5;
        let attacker = SocketAddr::from(([127, 0, 0, 66], 10_000 + port));
        c.handle_datagram(t, Origin::Client(attacker), b"7 bytes");
        while c.poll_transmit(t).is_some() {}
    }
    assert_eq!(c.drops(Dir::Up).get(DropReason::FlowTableFull), 0);
    assert_eq!(c.flows().len(), 65);
    // The plant was never evicted (never answered, too) and still sends through its flow.
    let id = c.flows().iter().find(|f| f.client == plant).map(|f| f.id);
    assert_eq!(id, Some(0));
    c.handle_datagram(1.0, Origin::Client(plant), b"sample");
    assert!(c.poll_transmit(1.0).is_some());
    // A second plant from a third address gets a flow.
    let other = SocketAddr::from(([127, 0, 0, 3], 4000));
    c.handle_datagram(1.1, Origin::Client(other), b"sample");
    assert!(c.poll_transmit(1.1).is_some());
    // 64 answered flows of one source: the 65th is refused, and none of them evicted.
    let many = |p: u16| SocketAddr::from(([127, 0, 0, 7], p));
    for p in 0..64u16 {
        c.handle_datagram(2.0, Origin::Client(many(p)), b"sample");
    }
    let ids: Vec<FlowId> = c
        .flows()
        .iter()
        .filter(|f| f.client.ip() == many(0).ip())
        .map(|f| f.id)
        .collect();
    assert_eq!(ids.len(), 64);
    while c.poll_transmit(2.0).is_some() {}
    for id in ids {
        c.handle_datagram(2.1, Origin::Upstream(id), b"reply");
    }
    while c.poll_transmit(2.1).is_some() {}
    c.handle_datagram(2.2, Origin::Client(many(64)), b"sample");
    assert_eq!(c.drops(Dir::Up).get(DropReason::SourceFlowCap), 1);
    let r = c.finish();
    assert_eq!(r.flows_source_evicted, 1024 - 64);
    assert_eq!(r.flows_early_evicted, 0);
}

/// One source flooding at 33,000 datagrams a second past a 10,000-a-second rate: a
/// second's worth, then its rate, is let through; a plant at another address loses none.
#[test]
fn one_source_sends_at_most_its_rate() {
    use std::net::SocketAddr;
    let mut c = ProxyCore::new(
        ProxyCoreConfig::default(),
        Impairments::none(),
        DelayFn(fixed(0.0)),
    )
    .rate_per_source(source_of_addr, 10_000.0);
    let flood = SocketAddr::from(([127, 0, 2, 1], 5000));
    let plant = SocketAddr::from(([127, 0, 0, 1], 4000));
    let (mut through, mut plant_through) = (0, 0);
    // 2 s: 33 datagrams of the flood a millisecond, one of the plant every 10 ms.
    for ms in 0..2000u32 {
        let t = f64::from(ms) * 1e-3;
        for _ in 0..33 {
            c.handle_datagram(t, Origin::Client(flood), b"flood!!");
        }
        if ms % 10 == 0 {
            c.handle_datagram(t, Origin::Client(plant), b"sample");
        }
        while let Some(out) = c.poll_transmit(t) {
            if out.client == plant {
                plant_through += 1;
            } else {
                through += 1;
            }
        }
    }
    assert_eq!(plant_through, 200);
    // 10,000 at once, then 10 a millisecond for 1.999 s.
    assert!(
        (29_900..=30_100).contains(&through),
        "{through} let through"
    );
    let dropped = c.drops(Dir::Up).get(DropReason::SourceRate);
    assert_eq!(dropped, 66_000 - through as u64);
}
