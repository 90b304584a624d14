//! Benchmark 2: fidelity of the whole runtime. A fleet of real plants (`plant --fleet P
//! --loop stop-and-wait`, one process) runs loops through the real `netem-proxy` (iSpace histogram) to a real
//! `controller`. From the plants' own RTT measurements: the KS distance to the target
//! histogram, and the latency the runtime adds (plant-observed RTT minus the delay the proxy
//! recorded for that sample; the plant whose RTT sequence matches a proxy flow's delays is
//! that flow; the added-latency rows pass only if every plant is matched, and print the
//! unmatched count). Baseline: a raw UDP ping-pong on loopback with an echo process; beside it
//! the same ping-pong through `netem-proxy --rtt const:0` (the proxy's own share of the
//! added latency), interleaved with the raw one.

use crate::proxy_record;
use crate::util::{self, quantile, us, Row};
use anyhow::{bail, Context};
use common::rtt::{RttModel, RttSpec};
use std::collections::BTreeMap;
use std::net::UdpSocket;
use std::process::Command;
use std::time::{Duration, Instant};

/// Loopback ping-pong RTTs (s) against an echo process: raw, and (second result)
/// through a real `netem-proxy --rtt const:0` in front of the same echo, interleaved in
/// blocks so both see the same machine load.
pub fn ping_pong(n: usize) -> anyhow::Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let mut c = Command::new(std::env::current_exe()?);
    c.arg("__echo");
    let mut e = util::spawn_server(c)?;
    let mut c = Command::new(util::proxy_bin());
    c.args(["--listen", "127.0.0.1:0", "--upstream", &e.addr.to_string()])
        .args(["--rtt", "const:0"]);
    let mut proxy = util::spawn_server(c)?;
    let raw = UdpSocket::bind("127.0.0.1:0")?;
    raw.connect(e.addr)?;
    let via = UdpSocket::bind("127.0.0.1:0")?;
    via.connect(proxy.addr)?;
    let mut out = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut buf = [0u8; 128];
    for k in 0..2 * n {
        let (s, v) = if (k / 100) % 2 == 0 {
            (&raw, &mut out.0)
        } else {
            (&via, &mut out.1)
        };
        s.set_read_timeout(Some(Duration::from_secs(1)))?;
        let t = Instant::now();
        s.send(&(k as u64).to_le_bytes())?;
        if s.recv(&mut buf).is_ok() {
            v.push(t.elapsed().as_secs_f64());
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    // The same raw ping-pong paced like the fidelity loop's events (one every PACED_GAP):
    // between them both processes sleep and this VM's vCPUs halt, and waking them costs
    // more than a back-to-back round trip does.
    let paced = crate::gaps::round_trips(&raw, PACED_GAP, (n / 4).max(1), false)?;
    util::terminate(&mut proxy.child)?;
    let _ = e.child.kill();
    let _ = e.child.wait();
    Ok((out.0, out.1, paced))
}

/// Event spacing of the fidelity loop: 40 plants, one round trip each per ~0.24 s.
const PACED_GAP: Duration = Duration::from_millis(6);

/// Kolmogorov-Smirnov distance between a sample and a CDF.
pub fn ks(sample: &[f64], cdf: impl Fn(f64) -> f64) -> f64 {
    let mut s: Vec<f64> = sample.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len() as f64;
    s.iter()
        .enumerate()
        .map(|(i, &x)| {
            let f = cdf(x);
            ((i + 1) as f64 / n - f).max(f - i as f64 / n)
        })
        .fold(0.0, f64::max)
}

/// [`run_one`] without recording, then with the controller recording every session
/// (`controller --mcap`), in the same run: recording must not move the figures.
pub fn run(plants: usize, secs: f64, period: f64) -> anyhow::Result<Vec<Row>> {
    let mut rows = run_one(plants, secs, period, false)?;
    rows.extend(run_one(plants, secs, period, true)?);
    Ok(rows)
}

pub fn run_one(plants: usize, secs: f64, period: f64, mcap: bool) -> anyhow::Result<Vec<Row>> {
    let tag = if mcap { " [controller --mcap]" } else { "" };
    let (fleet, flows) = fleet_loop(plants, secs, period, mcap)?;
    let m = match_plants(&fleet, &flows, plants)?;
    let model = RttModel::new(&RttSpec::BuiltinIspace, None, 0, 0.0)?;
    let hist = model.histogram().context("histogram")?;
    let d_obs = ks(&m.all_rtts, |x| hist.cdf(x));
    let injected: Vec<f64> = flows.values().flatten().copied().collect();
    let d_inj = ks(&injected, |x| hist.cdf(x));
    let (pp, via, paced) = ping_pong(2000)?;
    let to_send = fleet["sample_to_send_p50_s"].as_f64().unwrap_or(f64::NAN);
    let mut rows = vec![Row::new(
        &format!("{}{tag}", "2. fidelity: KS(plant-observed RTT, histogram)"),
        "<= 0.03",
        format!("{d_obs:.4} over {} loops", m.all_rtts.len()),
        format!("KS of the injected delays: {d_inj:.4}"),
    )
    .pass(d_obs <= 0.03 && m.all_rtts.len() >= 2000)];
    rows.extend(added_rows(&m, plants, tag, to_send, &pp, &paced));
    if !mcap {
        rows.push(proxy_row(&pp, &via));
    }
    Ok(rows)
}

/// The fleet's loop through the proxy to the controller (recording with `mcap`): the
/// fleet's summary and the proxy's uplink delays per flow, in order.
fn fleet_loop(
    plants: usize,
    secs: f64,
    period: f64,
    mcap: bool,
) -> anyhow::Result<(serde_json::Value, BTreeMap<u64, Vec<f64>>)> {
    let dir = util::scratch(if mcap {
        "fidelity-recording"
    } else {
        "fidelity"
    })?;
    let mut c = Command::new(util::controller_bin());
    c.args(["--listen", "127.0.0.1:0"]);
    if mcap {
        c.arg("--mcap").arg(dir.join("controller.mcap"));
    }
    let mut ctrl = util::spawn_server(c)?;
    let record = dir.join("record.csv");
    let mut proxy = util::spawn_server(proxy_record::ispace_proxy(ctrl.addr, 11, &record))?;
    let summary = dir.join("fleet.json");
    let st = Command::new(util::bin("plant"))
        .args([
            "--controller",
            &proxy.addr.to_string(),
            "--bind",
            "127.0.0.1:0",
        ])
        .args([
            "--fleet",
            &plants.to_string(),
            "--period",
            &period.to_string(),
        ])
        // The stop-and-wait loop: one sample outstanding per plant, so each plant's RTTs
        // are its proxy flow's delays in order (the periodic loop's samples in flight
        // would be another figure).
        .args(["--loop", "stop-and-wait"])
        .args([
            "--fleet-stagger-us",
            "1000",
            "--max-time",
            &secs.to_string(),
        ])
        .arg("--summary-json")
        .arg(&summary)
        .env("RUST_LOG", "warn")
        .status()?;
    if !st.success() {
        bail!("plant --fleet failed: {st}");
    }
    util::terminate(&mut proxy.child)?;
    util::terminate(&mut ctrl.child)?;
    let fleet = util::read_json(&summary)?;
    let mut flows: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for r in proxy_record::lines(&std::fs::read_to_string(&record)?, "up")? {
        flows.entry(r.flow).or_default().push(r.delay_s);
    }
    Ok((fleet, flows))
}

/// The plants' RTTs, the latency the runtime added to those matched with a proxy flow,
/// and how many plants were not matched.
struct Matched {
    all_rtts: Vec<f64>,
    added: Vec<f64>,
    unmatched: usize,
}

/// Each plant of the fleet's summary matched with the proxy flow whose delays its RTTs
/// follow.
fn match_plants(
    fleet: &serde_json::Value,
    flows: &BTreeMap<u64, Vec<f64>>,
    plants: usize,
) -> anyhow::Result<Matched> {
    let mut all_rtts = Vec::new();
    let mut added = Vec::new();
    let mut unmatched = 0usize;
    for p in fleet["per_plant"].as_array().context("per_plant")? {
        let rtts: Vec<f64> = p["rtts"]
            .as_array()
            .context("rtts")?
            .iter()
            .filter_map(|v| v.as_f64())
            .collect();
        all_rtts.extend_from_slice(&rtts);
        // Resent samples keep the one-to-one order (each sample is one uplink datagram
        // and, unless lost, one measured RTT), so plants with resends are kept too.
        let m = rtts.len().min(20);
        if m == 0 {
            unmatched += 1;
            continue;
        }
        let best = flows
            .values()
            .filter(|d| d.len() >= rtts.len() && d.len() <= rtts.len() + 1)
            .map(|d| {
                let diffs: Vec<f64> = (0..m).map(|k| (rtts[k] - d[k]).abs()).collect();
                (quantile(&diffs, 0.5), d)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match best {
            Some((score, d)) if score < 2e-3 => {
                added.extend(rtts.iter().zip(d.iter()).map(|(r, d)| r - d));
            }
            _ => unmatched += 1,
        }
    }
    // Every plant must be matched: an unmatched plant's loops are missing from the
    // added-latency figures, so they could hide exactly the loops that went wrong.
    // A plant missing from the fleet's summary counts as unmatched.
    let plants_seen = fleet["per_plant"].as_array().map_or(0, |a| a.len());
    unmatched += plants.saturating_sub(plants_seen);
    Ok(Matched {
        all_rtts,
        added,
        unmatched,
    })
}

/// The runtime-added latency rows (p50, p99) against the raw ping-pong `pp` and the same
/// paced like the loop.
fn added_rows(
    m: &Matched,
    plants: usize,
    tag: &str,
    to_send: f64,
    pp: &[f64],
    paced: &[f64],
) -> [Row; 2] {
    let (added, unmatched) = (&m.added, m.unmatched);
    let all_matched = unmatched == 0;
    let matched_text = format!(
        "{unmatched} of {plants} plants unmatched (a plant is matched when the median \
         of its first RTTs' differences to a proxy flow's delays is under 2 ms)"
    );
    let (q50, q99) = (quantile(paced, 0.5), quantile(paced, 0.99));
    let (a50, a99) = (quantile(added, 0.5), quantile(added, 0.99));
    let spread = format!(
        "p25 {}, p75 {}, p90 {}",
        us(quantile(added, 0.25)),
        us(quantile(added, 0.75)),
        us(quantile(added, 0.9))
    );
    let (p50, p99) = (quantile(pp, 0.5), quantile(pp, 0.99));
    [
        Row::new(
            &format!("{}{tag}", "2. runtime-added latency p50 (RTT - injected)"),
            "<= 50 us, every plant matched",
            format!(
                "{} ({spread}; {} loops matched, {matched_text}; the plant's own \
                 sample-to-send p50 {})",
                us(a50),
                added.len(),
                us(to_send)
            ),
            format!(
                "raw UDP ping-pong: {}; paced one per {} ms like the loop: {} \
                 (the loop crosses twice as many hops)",
                us(p50),
                PACED_GAP.as_millis(),
                us(q50)
            ),
        )
        .ratio(a50 / p50)
        .pass(a50 <= 50e-6 && all_matched),
        Row::new(
            &format!("{}{tag}", "2. runtime-added latency p99"),
            "<= 300 us, every plant matched",
            format!("{} ({unmatched} of {plants} plants unmatched)", us(a99)),
            format!(
                "raw UDP ping-pong: {}; paced like the loop: {}",
                us(p99),
                us(q99)
            ),
        )
        .ratio(a99 / p99)
        .pass(a99 <= 300e-6 && all_matched),
    ]
}

/// The proxy's own share: the ping-pong through `netem-proxy --rtt const:0` (`via`)
/// against the raw one (`pp`).
fn proxy_row(pp: &[f64], via: &[f64]) -> Row {
    let (p50, p99) = (quantile(pp, 0.5), quantile(pp, 0.99));
    let (v50, v99) = (quantile(via, 0.5), quantile(via, 0.99));
    Row::new(
        "2. of which the proxy: ping-pong through netem-proxy --rtt const:0, minus raw",
        "p50 <= 50 us, p99 <= 300 us",
        format!(
            "p50 {} / p99 {} added (through the proxy: {} / {})",
            us(v50 - p50),
            us(v99 - p99),
            us(v50),
            us(v99)
        ),
        format!("raw UDP ping-pong: {} / {}", us(p50), us(p99)),
    )
    .ratio(v50 / p50)
    .pass(v50 - p50 <= 50e-6 && v99 - p99 <= 300e-6)
}
