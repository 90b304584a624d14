//! The unkeyed attacks of docs/RELIABILITY.md ("Under attack") at full size, each while a
//! legitimate plant runs `turn90` (from 127.0.0.1; the attacker from another loopback IP),
//! against the same plant's run without the attack in front of the same processes:
//! 150 samples/s reporting an RTT of 3,600 s (`--middleware stream`); 10,000 plant ids, then
//! 20 new ones a millisecond; and through netem-proxy (`--rtt const:0.2`) 1,024 sources of
//! one 7-byte datagram each before the plant starts, and one source sending up to 33,000
//! datagrams a second (these two as the medians of three pairs: one run's J through a
//! 0.2 s RTT differs from the next by up to a third on this VM, attack or not).

use crate::util::{self, Row};
use proto::wire;
use std::net::{SocketAddr, UdpSocket};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The plant's figures: reached the goal, J, commands applied.
/// Whether the run reached the goal, its J (the summary's `j`, with the plant's weights:
/// the quantity judged), its commands applied and its J1 (the path-following term).
pub(crate) type Figures = (bool, f64, u64, f64);

/// The legitimate plant on `turn90` against `to`, in the stop-and-wait loop (the loop of
/// docs/RELIABILITY.md's attack tables), with `extra` flags; its figures.
pub(crate) fn plant(
    dir: &std::path::Path,
    name: &str,
    to: SocketAddr,
    extra: &[&str],
) -> anyhow::Result<Figures> {
    let summary = dir.join(format!("{name}.json"));
    let st = Command::new(util::bin("plant"))
        .args(["--controller", &to.to_string(), "--bind", "127.0.0.1:0"])
        .args([
            "--path",
            "turn90",
            "--max-time",
            "60",
            "--loop",
            "stop-and-wait",
        ])
        .args(extra)
        .arg("--summary-json")
        .arg(&summary)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .status()?;
    anyhow::ensure!(st.success(), "plant exited with {st}");
    let v = util::read_json(&summary)?;
    Ok((
        v["reached_goal"].as_bool().unwrap_or(false),
        v["j"].as_f64().unwrap_or(f64::NAN),
        v["commands_applied"].as_u64().unwrap_or(0),
        v["j1"].as_f64().unwrap_or(f64::NAN),
    ))
}

/// The processes in front of the plant: a controller with `ctrl_args`, and a proxy with
/// `--rtt const:0.2` in front of it if `proxied`; where the plant sends, the reports.
struct Setup {
    dir: std::path::PathBuf,
    ctrl: util::Server,
    proxy: Option<util::Server>,
    front: SocketAddr,
}

impl Setup {
    fn new(tag: &str, ctrl_args: &[&str], proxied: bool) -> anyhow::Result<Self> {
        let dir = util::scratch(tag)?;
        let mut c = Command::new(util::controller_bin());
        c.args(["--listen", "127.0.0.1:0", "--path", "turn90"])
            .args(ctrl_args)
            .arg("--report-json")
            .arg(dir.join("controller.json"));
        let ctrl = util::spawn_server(c)?;
        let proxy = if proxied {
            let mut p = Command::new(util::proxy_bin());
            p.args([
                "--listen",
                "127.0.0.1:0",
                "--upstream",
                &ctrl.addr.to_string(),
            ])
            .args(["--rtt", "const:0.2"])
            .arg("--report-json")
            .arg(dir.join("proxy.json"));
            Some(util::spawn_server(p)?)
        } else {
            None
        };
        let front = proxy.as_ref().map_or(ctrl.addr, |p| p.addr);
        Ok(Self {
            dir,
            ctrl,
            proxy,
            front,
        })
    }

    /// Stop both; the controller's and the proxy's reports.
    fn finish(mut self) -> anyhow::Result<(serde_json::Value, serde_json::Value)> {
        if let Some(p) = self.proxy.as_mut() {
            util::terminate(&mut p.child)?;
        }
        util::terminate(&mut self.ctrl.child)?;
        let c = util::read_json(&self.dir.join("controller.json"))?;
        let p = match self.proxy {
            Some(_) => util::read_json(&self.dir.join("proxy.json"))?,
            None => serde_json::Value::Null,
        };
        Ok((c, p))
    }
}

/// Run `attack` on a thread (given where to send) while the plant runs; what it sent.
fn during(
    s: &Setup,
    plant_args: &[&str],
    attack: impl FnOnce(SocketAddr, &AtomicBool) -> u64 + Send + 'static,
) -> anyhow::Result<(Figures, u64)> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let to = s.front;
    let t = std::thread::spawn(move || attack(to, &flag));
    let r = plant(&s.dir, "attacked", s.front, plant_args);
    stop.store(true, Ordering::Relaxed);
    let sent = t.join().unwrap_or(0);
    Ok((r?, sent))
}

fn row(what: &str, base: Figures, attacked: Figures, sent: u64, detail: String) -> Row {
    j_row(
        &format!("unkeyed plant J, {what} ({sent} datagrams; {detail}"),
        base,
        attacked,
        true,
    )
}

/// The row judging the plant's J under an attack against its run without: the goal reached
/// both times, J within 10 %, and `also`. `head` names the attack and opens the
/// parenthesis the commands applied and the J1s close.
pub(crate) fn j_row(head: &str, base: Figures, attacked: Figures, also: bool) -> Row {
    let ok = base.0 && attacked.0 && (attacked.1 - base.1).abs() <= 0.1 * base.1 && also;
    Row::new(
        &format!(
            "{head}; commands {} vs {}; J1 {:.4} vs {:.4})",
            attacked.2, base.2, attacked.3, base.3
        ),
        "goal, J within 10 %",
        format!("{:.4}", attacked.1),
        format!("{:.4} (no attack)", base.1),
    )
    .ratio(attacked.1 / base.1)
    .pass(ok)
}

fn drop_of(r: &serde_json::Value, reason: &str) -> u64 {
    r["counters"]["drops"][reason].as_u64().unwrap_or(0)
}

/// `ids` plant ids, then 20 new ones a millisecond; 150 samples/s of RTT 3,600 s; `flows`
/// one-datagram proxy sources; one source at up to `per_ms` datagrams a millisecond through
/// the proxy.
pub fn run(ids: u32, flows: usize, per_ms: u32) -> anyhow::Result<Vec<Row>> {
    let mut rows = vec![rtt_attack()?, ids_attack(ids)?];

    // Through a 0.2 s RTT one run's J differs from the next by up to a third on this VM,
    // attack or not: the medians of three pairs.
    let (base, attacked, sent, detail) = median_of(3, || flows_attack(flows))?;
    rows.push(row(
        &format!("{flows} one-datagram proxy sources before the run, RTT 0.2 s, medians of 3"),
        base,
        attacked,
        sent,
        detail,
    ));
    let (base, attacked, sent, detail) = median_of(3, || flood_attack(per_ms))?;
    rows.push(row(
        &format!(
            "one source at up to {per_ms},000 datagrams/s through the proxy, RTT 0.2 s, medians of 3"
        ),
        base,
        attacked,
        sent,
        detail,
    ));
    Ok(rows)
}

/// 150 samples/s reporting an RTT of 3,600 s against `--middleware stream`.
fn rtt_attack() -> anyhow::Result<Row> {
    let stream = ["--middleware", "stream"];
    let s = Setup::new("attack-rtt", &stream, false)?;
    let base = plant(&s.dir, "base", s.front, &stream)?;
    let (attacked, sent) = during(&s, &stream, |to, flag| {
        let Ok(sock) = UdpSocket::bind("127.0.3.2:0") else {
            return 0;
        };
        let mut k = 1;
        while !flag.load(Ordering::Relaxed) {
            let _ = sock.send_to(&wire::samples::at_rest(1, k, 3600.0), to);
            k += 1;
            std::thread::sleep(Duration::from_micros(6_667));
        }
        k - 1
    })?;
    let (c, _) = s.finish()?;
    let detail = format!("{} cpu_budget", drop_of(&c, "cpu_budget"));
    Ok(row(
        "150 samples/s of RTT 3,600 s, stream",
        base,
        attacked,
        sent,
        detail,
    ))
}

/// `ids` plant ids from one address, then 20 new ones a millisecond.
fn ids_attack(ids: u32) -> anyhow::Result<Row> {
    let s = Setup::new("attack-ids", &[], false)?;
    let base = plant(&s.dir, "base", s.front, &[])?;
    let (attacked, sent) = during(&s, &["--id", "7"], move |to, flag| {
        let Ok(sock) = UdpSocket::bind("127.0.3.1:0") else {
            return 0;
        };
        for id in 1_000..1_000 + ids {
            let _ = sock.send_to(&wire::samples::at_rest(id, 1, 0.0), to);
        }
        let mut id = 1_000 + ids;
        while !flag.load(Ordering::Relaxed) {
            for _ in 0..20 {
                let _ = sock.send_to(&wire::samples::at_rest(id, 1, 0.0), to);
                id += 1;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        u64::from(id - 1_000)
    })?;
    let (c, _) = s.finish()?;
    let detail = format!(
        "{} source_rate, {} source_session_cap, {} session_table_full",
        drop_of(&c, "source_rate"),
        drop_of(&c, "source_session_cap"),
        drop_of(&c, "session_table_full")
    );
    Ok(row(
        &format!("{ids} plant ids from one address, then 20 new a ms"),
        base,
        attacked,
        sent,
        detail,
    ))
}

/// One pair: the plant without and with an attack; what the attack sent; its drops.
type Pair = (Figures, Figures, u64, String);

/// `n` pairs: the median run without and the median run with the attack (by J), every
/// datagram the attacks sent, each pair's J and drops.
fn median_of(n: usize, mut pair: impl FnMut() -> anyhow::Result<Pair>) -> anyhow::Result<Pair> {
    let (mut base, mut attacked, mut sent, mut details) = (Vec::new(), Vec::new(), 0, Vec::new());
    for _ in 0..n {
        let (b, a, k, d) = pair()?;
        details.push(format!("J {:.4} vs {:.4}: {d}", a.1, b.1));
        base.push(b);
        attacked.push(a);
        sent += k;
    }
    let all_goal = base.iter().chain(&attacked).all(|f| f.0);
    let median = |v: &mut Vec<Figures>| {
        v.sort_by(|x, y| x.1.total_cmp(&y.1));
        v[v.len() / 2]
    };
    let (mut b, mut a) = (median(&mut base), median(&mut attacked));
    // A run that missed the goal fails the row.
    b.0 &= all_goal;
    a.0 &= all_goal;
    Ok((b, a, sent, details.join("; ")))
}

/// 1,024 sources of one 7-byte datagram each (from the plant's host), before the plant
/// runs through the proxy.
fn flows_attack(flows: usize) -> anyhow::Result<Pair> {
    let s = Setup::new("attack-flows", &[], true)?;
    let base = plant(&s.dir, "base", s.front, &[])?;
    let socks: Vec<UdpSocket> = (0..flows)
        .filter_map(|_| UdpSocket::bind("127.0.0.1:0").ok())
        .collect();
    for sock in &socks {
        let _ = sock.send_to(b"7 bytes", s.front);
    }
    std::thread::sleep(Duration::from_millis(300));
    let attacked = plant(&s.dir, "attacked", s.front, &[])?;
    let (_, p) = s.finish()?;
    let detail = format!(
        "flow_table_full {}, source_flow_cap {}, flows evicted {}",
        p["up"]["dropped"]["flow_table_full"].as_u64().unwrap_or(0),
        p["up"]["dropped"]["source_flow_cap"].as_u64().unwrap_or(0),
        p["flows_evicted"].as_u64().unwrap_or(0),
    );
    Ok((base, attacked, socks.len() as u64, detail))
}

/// One source (another IP than the plant's) at up to `per_ms` datagrams a millisecond
/// through the proxy while the plant runs.
fn flood_attack(per_ms: u32) -> anyhow::Result<Pair> {
    let s = Setup::new("attack-flood", &[], true)?;
    let base = plant(&s.dir, "base", s.front, &[])?;
    let (attacked, sent) = during(&s, &[], move |to, flag| {
        let Ok(sock) = UdpSocket::bind("127.0.2.1:0") else {
            return 0;
        };
        let mut sent = 0;
        while !flag.load(Ordering::Relaxed) {
            for _ in 0..per_ms {
                sent += u64::from(sock.send_to(b"flood!!", to).is_ok());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        sent
    })?;
    let (_, p) = s.finish()?;
    let up = &p["up"]["dropped"];
    let detail = format!(
        "{sent} sent, source_rate {}, flow_share {}, queue_full {}",
        up["source_rate"].as_u64().unwrap_or(0),
        up["flow_share"].as_u64().unwrap_or(0),
        up["queue_full"].as_u64().unwrap_or(0)
    );
    Ok((base, attacked, sent, detail))
}
