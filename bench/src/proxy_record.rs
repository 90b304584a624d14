//! The proxy the timing benches measure and its `--record` trace: `netem-proxy --rtt
//! builtin:ispace` with a fixed seed in front of one upstream, writing the delay it applied
//! to every datagram as `t_s,dir,flow,delay_s,rtt_s` lines.

use crate::util;
use std::net::SocketAddr;
use std::path::Path;
use std::process::Command;

/// One line of the trace: arrival at the proxy (s since its start), flow, applied delay (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recorded {
    pub t_s: f64,
    pub flow: u64,
    pub delay_s: f64,
}

/// `netem-proxy` on an ephemeral loopback port in front of `upstream`, drawing the iSpace
/// histogram with `seed` and recording to `record`; the caller adds its own flags.
pub fn ispace_proxy(upstream: SocketAddr, seed: u64, record: &Path) -> Command {
    let mut c = Command::new(util::proxy_bin());
    c.args([
        "--listen",
        "127.0.0.1:0",
        "--upstream",
        &upstream.to_string(),
    ])
    .args(["--rtt", "builtin:ispace", "--seed", &seed.to_string()])
    .arg("--record")
    .arg(record);
    c
}

/// The trace's lines of direction `dir` (`up` or `down`), in the order the proxy took the
/// datagrams in.
pub fn lines(text: &str, dir: &str) -> anyhow::Result<Vec<Recorded>> {
    let mut v = Vec::new();
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        if f.len() >= 4 && f[1] == dir {
            v.push(Recorded {
                t_s: f[0].parse()?,
                flow: f[2].parse()?,
                delay_s: f[3].parse()?,
            });
        }
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    #[test]
    fn lines_keep_one_direction_in_order() {
        let text = "t_s,dir,flow,delay_s,rtt_s\n1.5,up,3,0.25,0.25\n1.75,down,3,0.0,0.25\n2.0,up,4,0.125,0.25\n";
        let up = super::lines(text, "up").unwrap();
        assert_eq!(up.iter().map(|r| r.flow).collect::<Vec<_>>(), [3, 4]);
        assert_eq!((up[1].t_s, up[1].delay_s), (2.0, 0.125));
        assert_eq!(super::lines(text, "down").unwrap().len(), 1);
        assert!(super::lines("t_s,dir,flow,delay_s,rtt_s\n1.5,up,x,0.25,0.25\n", "up").is_err());
    }
}
