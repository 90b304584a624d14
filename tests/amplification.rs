//! No reflection amplifier (docs/PROTOCOL.md §12.3): the real controller, with every
//! middleware, keyed and unkeyed, sends an address it has not validated at most 3 times
//! the bytes it received from it, and answers in full once a sample reports applying one
//! of its replies. Prints the measured ratio of each.

use common::scenario::MiddlewareKind;
use ispace_integration::{controller, fixtures::sensor_at_rest, read_json, scratch};
use proto::auth::Key;
use proto::cookie::Cookie;
use proto::wire::{self, Packet, SensorPacket, CONTROL_LEN};
use std::net::UdpSocket;
use std::path::Path;
use std::time::Duration;

/// Unvalidated samples sent before validating (the reproduction sent 5).
const UNVALIDATED: u64 = 20;

fn sample(key: Option<&Key>, seq: u64, applied: u64, cookie: Option<&Cookie>) -> Vec<u8> {
    let s = SensorPacket {
        applied_sample_seq: applied,
        ..sensor_at_rest(1, 7, seq)
    };
    let mut b = Vec::new();
    wire::encode(&Packet::Sensor(s), &mut b);
    if let Some(k) = key {
        proto::auth::seal_with_cookie(k, cookie, &mut b);
    }
    b
}

/// Every datagram arriving until none has for 300 ms.
fn drain(sock: &UdpSocket) -> Vec<Vec<u8>> {
    sock.set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 2048];
    while let Ok(n) = sock.recv(&mut buf) {
        got.push(buf[..n].to_vec());
    }
    got
}

/// `echo_sample_seq` of a reply.
fn echo(key: Option<&Key>, reply: &[u8]) -> u64 {
    match proto::auth::decode(key, reply) {
        Ok(Packet::Control(c)) => c.echo_sample_seq,
        Ok(Packet::Reference(r)) => r.answer.echo_sample_seq,
        other => panic!("not a reply: {other:?}"),
    }
}

/// (bytes received from the controller, bytes sent to it) before validation, the bytes
/// and replies after it, and the controller's drops and withheld plans.
struct Measured {
    before: (u64, u64),
    after_replies: usize,
    after_long: usize,
    withheld: u64,
    dropped: u64,
}

fn measure(dir: &Path, mw: &str, key_file: Option<&Path>) -> Measured {
    let report = dir.join(format!("{mw}-{}.json", key_file.is_some()));
    let mut args = vec![
        "--path".to_string(),
        "ispace".into(),
        "--middleware".into(),
        mw.into(),
        "--report-json".into(),
        report.display().to_string(),
    ];
    let key = key_file.map(|k| {
        args.extend(["--key-file".into(), k.display().to_string()]);
        Key::from_file_bytes(&std::fs::read(k).unwrap()).unwrap()
    });
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (mut c, addr) = controller("127.0.0.1:0", &args);
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.connect(addr).unwrap();
    let (mut sent, mut got) = (0u64, 0u64);
    // Keyed: the first sample is answered with a cookie (docs/PROTOCOL.md §20), shorter
    // than the sample; the next ones carry it.
    let mut cookie = None;
    let mut first_seq = 1;
    if let Some(k) = key.as_ref() {
        let b = sample(Some(k), 1, 0, None);
        sent += b.len() as u64;
        sock.send(&b).unwrap();
        let r = drain(&sock);
        got += r.iter().map(|b| b.len() as u64).sum::<u64>();
        cookie = r
            .iter()
            .find_map(|b| proto::cookie::plant_accept(Some(k), b, 1, 7, 1).ok());
        assert!(
            cookie.is_some(),
            "{mw}: a cookie reply to the first keyed sample"
        );
        first_seq = 2;
    }
    for seq in first_seq..=UNVALIDATED {
        let b = sample(key.as_ref(), seq, 0, cookie.as_ref());
        sent += b.len() as u64;
        sock.send(&b).unwrap();
    }
    let replies = drain(&sock);
    got += replies.iter().map(|r| r.len() as u64).sum::<u64>();
    assert!(!replies.is_empty(), "{mw}: the first sample is answered");
    // Validate with the first reply's sample, then five more samples.
    let first = echo(key.as_ref(), &replies[0]);
    for seq in UNVALIDATED + 1..=UNVALIDATED + 6 {
        let applied = if seq == UNVALIDATED + 1 { first } else { 0 };
        sock.send(&sample(key.as_ref(), seq, applied, cookie.as_ref()))
            .unwrap();
    }
    let after = drain(&sock);
    let plain = CONTROL_LEN
        + if key.is_some() {
            proto::auth::TAG_LEN
        } else {
            0
        };
    c.terminate();
    let r = read_json(&report);
    Measured {
        before: (got, sent),
        after_replies: after.len(),
        after_long: after.iter().filter(|a| a.len() > plain).count(),
        withheld: r["counters"]["plans_withheld"].as_u64().unwrap(),
        dropped: r["counters"]["drops"]["unvalidated_address"]
            .as_u64()
            .unwrap_or(0),
    }
}

#[test]
fn no_middleware_sends_an_unvalidated_address_more_than_three_times_what_it_received() {
    let dir = scratch("amplification");
    let key = dir.join("k.key");
    std::fs::write(&key, "test key: 0123456789abcdef0123456789abcdef\n").unwrap();
    for keyed in [false, true] {
        for kind in MiddlewareKind::all() {
            let mw = kind.as_str();
            let m = measure(&dir, mw, keyed.then_some(key.as_path()));
            let (got, sent) = m.before;
            let ratio = got as f64 / sent as f64;
            eprintln!(
                "{mw:>8} keyed {keyed:>5}: {UNVALIDATED} unvalidated samples, {sent} B in, {got} B out, ratio {ratio:.2}; \
                 plans withheld {}, replies withheld {}; after validation {} replies, {} with a plan",
                m.withheld, m.dropped, m.after_replies, m.after_long
            );
            assert!(got <= 3 * sent, "{mw} keyed {keyed}: {got} B for {sent} B");
            // Validated: every sample answered, plans included where the middleware
            // plans.
            assert_eq!(m.after_replies, 6, "{mw} keyed {keyed}");
            if mw == "stream" {
                assert!(m.withheld > 0, "the first plans do not fit the budget");
                assert!(m.after_long > 0, "validated: plans are sent");
            }
        }
    }
}
