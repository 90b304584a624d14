//! The keyed controller under the attacks of docs/RELIABILITY.md ("Under attack"): no
//! session before a cookie, the replay window per (plant id, epoch), migration only to a
//! validated address, older epochs refused after eviction.

use super::ControllerCore;
use crate::path::Path;
use crate::plant_core::{PlantConfig, PlantCore};
use crate::ugv::UgvParams;
use proto::auth::{open, Key};
use proto::cookie::{self, CookieSecret, COOKIE_REPLY_LEN};
use proto::wire::Packet;
use std::sync::Arc;

fn key() -> Arc<Key> {
    Arc::new(Key::new(b"0123456789abcdef0123456789abcdef").unwrap())
}

fn controller(secret: u8) -> ControllerCore<u32> {
    let path = Path::builtin("turn90").unwrap();
    let mut c = crate::fixtures::controller(&path, "gsm");
    c.set_key(key());
    c.set_cookie_secret(CookieSecret::new([secret; cookie::SECRET_LEN]));
    c
}

fn plant(epoch: u64) -> PlantCore {
    let cfg = PlantConfig {
        key: Some(key()),
        epoch,
        ..PlantConfig::default()
    };
    PlantCore::new(cfg, UgvParams::ana2(), Path::builtin("turn90").unwrap())
}

/// Run `plant` at address `addr` against `ctrl` from `t` for `ticks` ticks, every reply
/// delivered at once; the sealed samples it sent.
fn run(
    ctrl: &mut ControllerCore<u32>,
    plant: &mut PlantCore,
    addr: u32,
    t: &mut f64,
    ticks: usize,
) -> Vec<Vec<u8>> {
    let mut sent = Vec::new();
    for _ in 0..ticks {
        *t = plant.poll_timeout().unwrap().max(*t);
        plant.handle_timeout(*t);
        while let Some(s) = plant.poll_transmit() {
            ctrl.handle_datagram(*t, addr, &s);
            sent.push(s);
        }
        while let Some((to, r)) = ctrl.poll_transmit() {
            if to == addr {
                plant.handle_datagram(*t + 1e-4, &r);
            }
        }
    }
    sent
}

/// Everything the controller queued: (to the plant's address, cookie replies elsewhere,
/// commands elsewhere).
fn drain(ctrl: &mut ControllerCore<u32>, plant_addr: u32) -> (usize, usize, usize) {
    let (mut own, mut cookies, mut commands) = (0, 0, 0);
    while let Some((to, r)) = ctrl.poll_transmit() {
        if to == plant_addr {
            own += 1;
        } else if cookie::is_reply(&r) {
            assert_eq!(r.len(), COOKIE_REPLY_LEN);
            cookies += 1;
        } else {
            commands += 1;
        }
    }
    (own, cookies, commands)
}

#[test]
fn a_captured_packet_from_ten_thousand_addresses_opens_no_session() {
    let mut ctrl = controller(1);
    let mut p = plant(50);
    let mut t = 0.0;
    let sent = run(&mut ctrl, &mut p, 1, &mut t, 20);
    assert_eq!(ctrl.sessions(), 1);
    let served = p.counters().commands_applied;
    assert!(served >= 15, "{served} commands in 20 ticks");
    // The attacker replays the last sample it captured from 10,000 other addresses: the
    // window of (plant id, epoch) has seen it, whatever the address.
    let captured = sent.last().unwrap().clone();
    for a in 1000..11_000 {
        ctrl.handle_datagram(t, a, &captured);
    }
    assert_eq!(ctrl.counters().drops.get("replay"), 10_000);
    assert_eq!(drain(&mut ctrl, 1), (0, 0, 0), "nothing sent for a replay");
    // A restarted controller (a new secret, an empty table) answers the same packet from
    // 10,000 addresses with cookie replies only, shorter than the packet, and opens nothing.
    let mut fresh = controller(2);
    fresh.set_seq_base(1_000_000);
    for a in 1000..11_000 {
        fresh.handle_datagram(t, a, &captured);
    }
    assert_eq!(fresh.sessions(), 0);
    assert_eq!(drain(&mut fresh, 1), (0, 10_000, 0));
    assert!(COOKIE_REPLY_LEN < captured.len());
    // The genuine plant goes on being served by both.
    run(&mut ctrl, &mut p, 1, &mut t, 20);
    assert!(p.counters().commands_applied >= served + 19);
    let before = p.counters().commands_applied;
    run(&mut fresh, &mut p, 1, &mut t, 20);
    assert!(p.counters().commands_applied >= before + 18);
    assert_eq!(fresh.sessions(), 1);
}

#[test]
fn a_session_moves_only_to_a_validated_address() {
    let mut ctrl = controller(1);
    let mut p = plant(50);
    let mut t = 0.0;
    run(&mut ctrl, &mut p, 1, &mut t, 10);
    let before = p.counters().commands_applied;
    // The plant's address changes (a NAT rebinding): the first sample from the new address
    // gets a cookie reply, the session stays where it was; the next one moves it.
    run(&mut ctrl, &mut p, 2, &mut t, 10);
    assert_eq!(ctrl.counters().migrations, 1);
    assert_eq!(ctrl.sessions(), 1);
    assert!(p.counters().commands_applied >= before + 8);
    // A cookie made for another address is refused: a sample sealed with it gets a cookie
    // reply for its own source, and the session does not move.
    let mut q = plant(50);
    q.handle_timeout(t);
    let s = q.poll_transmit().unwrap();
    ctrl.handle_datagram(t, 3, &s);
    assert_eq!(drain(&mut ctrl, 2), (0, 1, 0));
    assert_eq!(ctrl.counters().migrations, 1);
}

#[test]
fn replays_keep_no_session_alive_and_old_epochs_stay_refused() {
    let mut ctrl = controller(1);
    let mut old = plant(49);
    let mut t = 0.0;
    let old_sent = run(&mut ctrl, &mut old, 1, &mut t, 5);
    let mut p = plant(50);
    let sent = run(&mut ctrl, &mut p, 1, &mut t, 5);
    assert_eq!(ctrl.counters().epoch_resets, 1);
    // Replays of a taken sample every second do not keep the session alive: it is evicted
    // after `session_idle` as if nothing came.
    let idle = ctrl.config().session_idle;
    for k in 1..=(idle as usize + 1) {
        ctrl.handle_datagram(t + k as f64, 1, &sent[2]);
    }
    ctrl.handle_timeout(t + idle + 1.0);
    assert_eq!(ctrl.sessions(), 0);
    // The older epoch's packets stay refused after the session is gone, without a cookie
    // reply (from any address).
    for a in [1, 7] {
        ctrl.handle_datagram(t + idle + 2.0, a, &old_sent[3]);
    }
    assert_eq!(ctrl.counters().drops.get("old_epoch"), 2);
    assert_eq!(drain(&mut ctrl, 0), (0, 0, 0));
    // A cookie reply opens only as what it claims: sealed with the key.
    let forged = cookie::reply(
        &Key::new(b"not the key, but long enough").unwrap(),
        &cookie::CookieReply {
            plant_id: 1,
            epoch: 50,
            echo_sample_seq: 1,
            cookie: [0; cookie::COOKIE_LEN],
        },
        1,
    );
    assert!(open(&key(), &forged).is_err());
    assert!(!p.handle_datagram(t, &forged));
    assert_eq!(p.counters().drops.get("bad_tag"), 1);
    assert!(matches!(
        proto::auth::decode(Some(&key()), &sent[0]),
        Ok(Packet::Sensor(_))
    ));
}
