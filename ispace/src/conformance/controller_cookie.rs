//! §20 cases (keyed): a sample the session took, sent again from a second address, gets
//! nothing; a new sample from the second address gets a cookie reply, and with the cookie,
//! its answer there.

use super::case::{section as s, Report};
use super::controller::Plant;
use proto::auth;
use proto::cookie;
use proto::wire::{self, Packet};
use std::net::UdpSocket;
use std::time::Duration;

/// A second loopback socket of the tester: a second address of the same plant.
struct Elsewhere(UdpSocket);

impl Elsewhere {
    fn recv(&self, wait: Duration) -> Option<Vec<u8>> {
        self.0.set_read_timeout(Some(wait)).ok()?;
        let mut buf = [0u8; 2048];
        let (n, _) = self.0.recv_from(&mut buf).ok()?;
        Some(buf[..n].to_vec())
    }
}

pub(super) fn cookie_cases(p: &mut Plant, r: &mut Report) {
    let ids = ["cookie.replay_elsewhere", "cookie.migration"];
    let (Some(key), Some(peer)) = (p.link.key().cloned(), p.link.peer()) else {
        for id in ids {
            r.not_applicable(id, s::COOKIE, "no --key-file");
        }
        return;
    };
    let other = match UdpSocket::bind("127.0.0.1:0") {
        Ok(u) => Elsewhere(u),
        Err(e) => {
            for id in ids {
                r.check(id, s::COOKIE, Err(format!("no second socket: {e}")));
            }
            return;
        }
    };
    r.check(
        ids[0],
        s::COOKIE,
        (|| {
            let q = p.next();
            let x = p.ask(&q)?;
            // What went out last for this sample (with the cookie if one was asked for).
            let taken = p.link.wire(&Packet::Sensor(x.sent));
            let _ = other.0.send_to(&taken, peer);
            if let Some(b) = other.recv(p.link.silence()) {
                return Err(format!(
                    "a sample already taken, from a second address, answered with {} bytes",
                    b.len()
                ));
            }
            Ok(format!(
                "sample {} again from a second address: no answer in {}",
                q.sample_seq,
                super::link::ms(p.link.silence())
            ))
        })(),
    );
    r.check(
        ids[1],
        s::COOKIE,
        (|| {
            let q = p.next();
            let _ = other.0.send_to(&p.link.wire(&Packet::Sensor(q)), peer);
            let wait = super::link::ANSWER_WAIT;
            let got = other.recv(wait).ok_or("no answer at the second address")?;
            if !cookie::is_reply(&got) {
                return Err(format!(
                    "a new address answered at once, without a cookie: {}",
                    p.describe(&got)
                ));
            }
            let reply = cookie::open_reply(&key, &got).map_err(|e| e.reason().to_string())?;
            if (reply.plant_id, reply.epoch, reply.echo_sample_seq)
                != (q.header.plant_id, q.header.epoch, q.sample_seq)
            {
                return Err(format!("a cookie reply for {reply:?}"));
            }
            let mut b = Vec::new();
            wire::encode(&Packet::Sensor(q), &mut b);
            auth::seal_with_cookie(&key, Some(&reply.cookie), &mut b);
            let _ = other.0.send_to(&b, peer);
            let got = other
                .recv(wait)
                .ok_or("no answer to the sample with its cookie")?;
            match p.link.open(&got) {
                Ok(Packet::Control(c)) if c.echo_sample_seq == q.sample_seq => Ok(format!(
                    "a {}-byte cookie reply, then sample {} answered at the new address",
                    cookie::COOKIE_REPLY_LEN,
                    q.sample_seq
                )),
                _ => Err(format!(
                    "with the cookie, answered with {}",
                    p.describe(&got)
                )),
            }
        })(),
    );
}
