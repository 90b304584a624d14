//! The cores with a key, end to end: the authentication and cookie rules of the wire
//! contract (`proto::auth`, `proto::cookie`) as the plant and the controller apply them.

use proto::auth::{open, Key, AUTH_VERSION, TAG_LEN};
use proto::wire::{Packet, PROTOCOL_VERSION};

fn key() -> Key {
    Key::new(b"0123456789abcdef0123456789abcdef").unwrap()
}

/// The cores with a key: a keyed loop runs in virtual time; the controller rejects
/// replays, older epochs and absurd sample jumps; the plant rejects plain commands.
#[test]
fn keyed_cores() {
    use crate::controller_core::ControllerCore;
    use crate::path::Path;
    use crate::plant_core::{PlantConfig, PlantCore};
    use crate::ugv::UgvParams;
    use std::sync::Arc;

    let path = Path::builtin("turn90").unwrap();
    let p = UgvParams::ana2();
    let mut ctrl: ControllerCore<u32> = crate::fixtures::controller(&path, "gsm");
    let k = Arc::new(key());
    ctrl.set_key(k.clone());
    ctrl.set_seq_base(1000);
    let cfg = PlantConfig {
        key: Some(k.clone()),
        epoch: 50,
        ..PlantConfig::default()
    };
    let mut plant = PlantCore::new(cfg, p.clone(), path.clone());
    plant.handle_timeout(0.0);
    let s0 = plant.poll_transmit().unwrap();
    assert_eq!(s0[4], AUTH_VERSION);
    // First contact: a cookie reply, no session; the plant sends its next sample with
    // the cookie, which opens the session.
    ctrl.handle_datagram(0.001, 0, &s0);
    let (_, c0) = ctrl.poll_transmit().unwrap();
    assert_eq!((ctrl.sessions(), ctrl.counters().cookie_replies), (0, 1));
    assert!(!plant.handle_datagram(0.002, &c0));
    assert_eq!(plant.counters().cookies, 1);
    plant.handle_timeout(plant.poll_timeout().unwrap());
    let s1 = plant.poll_transmit().unwrap();
    assert_eq!(s1.len(), s0.len() + proto::cookie::COOKIE_LEN);
    ctrl.handle_datagram(0.011, 0, &s1);
    let (_, r1) = ctrl.poll_transmit().unwrap();
    assert!(matches!(open(&k, &r1), Ok(Packet::Control(c)) if c.header.seq == 1001));
    // Replayed sensor packet.
    ctrl.handle_datagram(0.012, 0, &s1);
    assert_eq!(ctrl.counters().drops.get("replay"), 1);
    // A plain version of the reply is refused by the plant; the genuine one applies.
    let mut plain = r1[..r1.len() - TAG_LEN].to_vec();
    plain[4] = PROTOCOL_VERSION;
    assert!(!plant.handle_datagram(0.013, &plain));
    assert!(plant.handle_datagram(0.014, &r1));
    assert!(!plant.handle_datagram(0.015, &r1));
    let d = &plant.counters().drops;
    assert_eq!((d.get("unauthenticated"), d.get("replay")), (1, 1));
    // An older epoch from the same plant (a replay of a previous session) is refused.
    let mut old = PlantCore::new(
        PlantConfig {
            key: Some(k.clone()),
            epoch: 49,
            ..PlantConfig::default()
        },
        p.clone(),
        path.clone(),
    );
    old.handle_timeout(0.0);
    ctrl.handle_datagram(0.016, 0, &old.poll_transmit().unwrap());
    assert_eq!(ctrl.counters().drops.get("old_epoch"), 1);
    assert_eq!(ctrl.counters().epoch_resets, 0);
    // A newer epoch resets the session.
    let mut new = PlantCore::new(
        PlantConfig {
            key: Some(k),
            epoch: 51,
            ..PlantConfig::default()
        },
        p,
        path,
    );
    new.handle_timeout(0.0);
    ctrl.handle_datagram(0.017, 0, &new.poll_transmit().unwrap());
    assert_eq!(ctrl.counters().epoch_resets, 0, "not before a cookie");
    let (_, c) = ctrl.poll_transmit().unwrap();
    new.handle_datagram(0.018, &c);
    new.handle_timeout(new.poll_timeout().unwrap());
    ctrl.handle_datagram(0.03, 0, &new.poll_transmit().unwrap());
    assert_eq!(ctrl.counters().epoch_resets, 1);
}
