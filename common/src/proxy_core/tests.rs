//! Unit tests of [`super::ProxyCore`]: flow table bound and idle eviction by `now`, pairing,
//! drops by reason, release order, determinism for a seed, `poll_timeout`.

use super::*;
use crate::rtt::SplitPolicy;
use crate::rtt::{Dir, DirImpairments, DropReason, Impairments, RttModel, RttPairing, RttSpec};

type Fn1 = fn(Dir) -> Option<f64>;

fn trace(text: &str, split: SplitPolicy) -> RttPairing<FlowId> {
    let m = RttModel::new(&RttSpec::Trace("t".into()), Some(text), 0, 0.0).unwrap();
    RttPairing::new(m, split)
}

fn fixed(up: f64, down: f64) -> impl FnMut(Dir) -> Option<f64> {
    move |d| Some(if d == Dir::Up { up } else { down })
}

fn cfg() -> ProxyCoreConfig {
    ProxyCoreConfig {
        max_flows: 2,
        idle_timeout: 1.0,
        queue: 8,
        max_datagram: 10,
        record: true,
    }
}

fn drain<K: Eq + std::hash::Hash + Clone, D: DelaySource>(
    c: &mut ProxyCore<K, D>,
    now: f64,
) -> Vec<Transmit<K>> {
    std::iter::from_fn(|| c.poll_transmit(now)).collect()
}

fn events<K: Eq + std::hash::Hash + Clone, D: DelaySource>(
    c: &mut ProxyCore<K, D>,
) -> Vec<FlowEvent<K>> {
    std::iter::from_fn(|| c.poll_event()).collect()
}

#[test]
fn the_flow_table_is_bounded_and_idle_flows_go_by_now() {
    let mut c = ProxyCore::new(cfg(), Impairments::none(), DelayFn(fixed(0.0, 0.0)));
    for (t, k) in [(0.0, 'a'), (0.1, 'b'), (0.5, 'c')] {
        c.handle_datagram(t, Origin::Client(k), b"x");
    }
    assert_eq!(c.drops(Dir::Up).get(DropReason::FlowTableFull), 1);
    assert_eq!(
        events(&mut c),
        vec![
            FlowEvent::Opened {
                flow: 0,
                client: 'a'
            },
            FlowEvent::Opened {
                flow: 1,
                client: 'b'
            },
        ]
    );
    assert_eq!(drain(&mut c, 0.5).len(), 2);
    // 'b' replies keep flow 1 active; at 1.05 only 'a' (last seen at 0) is idle.
    c.handle_datagram(0.2, Origin::Upstream(1), b"r");
    assert_eq!(drain(&mut c, 0.2).len(), 1);
    c.handle_idle_check(1.05);
    assert_eq!(
        events(&mut c),
        vec![FlowEvent::Evicted {
            flow: 0,
            client: 'a'
        }]
    );
    // A new client takes the room; then 'b' goes idle too and makes room for 'd'.
    c.handle_datagram(1.1, Origin::Client('c'), b"x");
    c.handle_datagram(1.3, Origin::Client('d'), b"x");
    assert_eq!(
        events(&mut c),
        vec![
            FlowEvent::Opened {
                flow: 2,
                client: 'c'
            },
            FlowEvent::Evicted {
                flow: 1,
                client: 'b'
            },
            FlowEvent::Opened {
                flow: 3,
                client: 'd'
            },
        ]
    );
    // A reply through an evicted flow has nowhere to go.
    c.handle_datagram(1.4, Origin::Upstream(0), b"r");
    assert_eq!(c.drops(Dir::Down).get(DropReason::UnknownFlow), 1);
    let r = c.finish();
    assert_eq!((r.flows_created, r.flows_evicted), (4, 2));
    assert_eq!((r.up.received, r.down.received), (5, 2));
    assert_eq!(r.up.dropped.get(DropReason::Shutdown), 2);
}

#[test]
fn a_flow_with_queued_datagrams_is_not_idle() {
    let mut c = ProxyCore::new(cfg(), Impairments::none(), DelayFn(fixed(5.0, 0.0)));
    c.handle_datagram(0.0, Origin::Client(7u32), b"x");
    c.handle_idle_check(3.0);
    assert_eq!(events(&mut c).len(), 1, "only the opening");
    let tx = drain(&mut c, 5.0);
    assert_eq!(
        (tx.len(), tx[0].flow, tx[0].client, tx[0].at),
        (1, 0, 7, 5.0)
    );
    c.handle_idle_check(5.0);
    assert_eq!(
        events(&mut c),
        vec![FlowEvent::Evicted { flow: 0, client: 7 }]
    );
}

#[test]
fn an_uplink_and_its_reply_share_one_rtt() {
    let pairing = trace("0.2\n0.4\n", SplitPolicy::Fraction(0.25));
    let mut c = ProxyCore::new(cfg(), Impairments::none(), pairing);
    c.handle_datagram(1.0, Origin::Client(1u8), b"req");
    let up = drain(&mut c, 2.0);
    assert_eq!(up.len(), 1);
    assert!((up[0].at - 1.05).abs() < 1e-12);
    c.handle_datagram(1.1, Origin::Upstream(up[0].flow), b"rep");
    // The reply takes the queued share: 0.15 of the same 0.2 s.
    assert!((c.poll_timeout().unwrap() - 1.25).abs() < 1e-12);
    let rec: Vec<DelayRecord> = std::iter::from_fn(|| c.poll_record()).collect();
    assert_eq!(rec.len(), 2);
    assert!(rec.iter().all(|r| r.rtt == 0.2 && r.flow == 0));
    assert!((rec[0].delay + rec[1].delay - 0.2).abs() < 1e-12);
    // A second reply has no share queued: a fresh RTT (0.4), its downlink share 0.3.
    c.handle_datagram(1.2, Origin::Upstream(0), b"rep");
    assert!((c.poll_record().unwrap().delay - 0.3).abs() < 1e-12);
    let r = c.finish();
    assert_eq!(r.applied_delay_s.rtt.count, 2);
    assert_eq!(r.down.dropped.get(DropReason::Shutdown), 2);
}

#[test]
fn every_drop_is_counted_by_reason() {
    let lossy = DirImpairments {
        loss: 1.0,
        ..Default::default()
    };
    let small = ProxyCoreConfig { queue: 2, ..cfg() };
    // Uplink: oversize, loss; downlink: queue_full, invalid_delay, delay_none, send_error.
    let mut n = 0;
    let delay = move |d: Dir| {
        n += 1;
        match (d, n) {
            (Dir::Down, 4) => Some(f64::INFINITY),
            (Dir::Down, 5) => None,
            _ => Some(1.0),
        }
    };
    let mut c = ProxyCore::new(
        small,
        Impairments::new(DirImpairments::default(), DirImpairments::default(), 1),
        DelayFn(delay),
    );
    c.handle_datagram(0.0, Origin::Client(1u8), &[0; 11]);
    c.handle_datagram(0.0, Origin::Client(1u8), &[0; 10]);
    for _ in 0..4 {
        c.handle_datagram(0.0, Origin::Upstream(0), b"r");
    }
    c.handle_datagram(0.0, Origin::Upstream(0), &[0; 11]);
    let up = c.drops(Dir::Up).clone();
    let down = c.drops(Dir::Down).clone();
    assert_eq!(up.0.len(), 1);
    assert_eq!(up.get(DropReason::Oversize), 1);
    assert_eq!(
        [
            DropReason::QueueFull,
            DropReason::InvalidDelay,
            DropReason::DelayNone,
            DropReason::Oversize
        ]
        .map(|r| down.get(r)),
        [1, 1, 1, 1]
    );
    let tx = drain(&mut c, 1.0);
    c.handle_sent(tx[0].dir, tx[0].at, 1.0, true);
    c.handle_sent(tx[1].dir, tx[1].at, 1.0, false);
    let r = c.finish();
    assert_eq!(
        (r.up.forwarded, r.down.dropped.get(DropReason::SendError)),
        (1, 1)
    );

    let mut l = ProxyCore::new(
        cfg(),
        Impairments::new(lossy, DirImpairments::default(), 1),
        DelayFn(fixed(0.0, 0.0)),
    );
    l.handle_datagram(0.0, Origin::Client(1u8), b"x");
    assert_eq!(l.drops(Dir::Up).get(DropReason::Loss), 1);
    assert!(l.poll_record().is_none(), "a lost datagram draws no delay");
}

#[test]
fn a_flow_whose_socket_failed_drops_its_queued_uplinks() {
    let mut c = ProxyCore::new(cfg(), Impairments::none(), DelayFn(fixed(0.0, 0.0)));
    c.handle_datagram(0.0, Origin::Client(1u8), b"x");
    assert_eq!(
        events(&mut c),
        vec![FlowEvent::Opened { flow: 0, client: 1 }]
    );
    c.handle_open_failed(0);
    assert!(drain(&mut c, 0.0).is_empty());
    assert_eq!(c.drops(Dir::Up).get(DropReason::SendError), 1);
    // The next datagram of the client tries a new flow.
    c.handle_datagram(0.1, Origin::Client(1u8), b"x");
    assert_eq!(
        events(&mut c),
        vec![FlowEvent::Opened { flow: 1, client: 1 }]
    );
    assert_eq!(c.finish().flows_created, 1);
}

#[test]
fn releases_in_time_order_ties_in_arrival_order_and_poll_timeout_follows() {
    let delays = [0.3, 0.1, 0.0, 0.2, 0.1];
    let mut i = 0;
    let delay = move |_: Dir| {
        i += 1;
        Some(delays[i - 1])
    };
    let mut c = ProxyCore::new(cfg(), Impairments::none(), DelayFn(delay));
    assert_eq!(c.poll_timeout(), None);
    for (k, t) in [0.0, 0.0, 0.1, 0.0, 0.0].into_iter().enumerate() {
        c.handle_datagram(t, Origin::Client(1u8), &[k as u8]);
    }
    assert_eq!(c.poll_timeout(), Some(0.1));
    assert!(c.poll_transmit(0.099).is_none());
    let order: Vec<(f64, u8)> = drain(&mut c, 1.0)
        .into_iter()
        .map(|t| (t.at, t.payload[0]))
        .collect();
    // 1 and 2 (arrived later) and 4 are due at 0.1, in arrival order.
    assert_eq!(
        order,
        vec![(0.1, 1), (0.1, 2), (0.1, 4), (0.2, 3), (0.3, 0)]
    );
    assert_eq!((c.poll_timeout(), c.queued()), (None, 0));
}

#[test]
fn deterministic_for_a_seed() {
    let imp = DirImpairments {
        loss: 0.2,
        duplicate: 0.2,
        corrupt: 0.2,
        ..Default::default()
    };
    let run = |seed: u64| {
        let m = RttModel::new(&RttSpec::BuiltinIspace, None, seed, 0.0).unwrap();
        let big = ProxyCoreConfig {
            queue: 4096,
            ..cfg()
        };
        let mut c = ProxyCore::new(
            big,
            Impairments::new(imp, imp, seed),
            RttPairing::new(m, SplitPolicy::Fraction(0.5)),
        );
        let mut out = Vec::new();
        for k in 0..200u32 {
            let t = f64::from(k) * 0.01;
            c.handle_datagram(t, Origin::Client(k % 2), &k.to_le_bytes());
            c.handle_datagram(t, Origin::Upstream(u64::from(k % 2)), &k.to_be_bytes());
            out.extend(drain(&mut c, t));
        }
        out.extend(drain(&mut c, f64::INFINITY));
        (out, c.finish().up.dropped)
    };
    let (a, da) = run(3);
    let (b, db) = run(3);
    assert!(a.len() > 200 && da.total() > 0);
    assert_eq!((&a, &da), (&b, &db));
    assert_ne!(a, run(4).0);
}

#[test]
fn records_are_kept_only_when_asked() {
    let quiet = ProxyCoreConfig {
        record: false,
        ..cfg()
    };
    let f: Fn1 = |_| Some(0.0);
    let mut c = ProxyCore::new(quiet, Impairments::none(), DelayFn(f));
    c.handle_datagram(0.0, Origin::Client(1u8), b"x");
    assert!(c.poll_record().is_none());
    assert_eq!(c.counts(Dir::Up).received, 1);
}
