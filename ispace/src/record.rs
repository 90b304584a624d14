//! `run.mcap`, the recording `ispace run` and `ispace sim` leave beside their other
//! outputs (the `recording` crate; docs/RECORDING.md).

use anyhow::Context;
use common::proxy_core::DelayRecord;
use common::rtt::Dir;
use common::scenario::Resolved;
use recording::{Crcs, RecordSummary, Recorder, TimeBase};
use serde_json::{json, Value};
use std::path::Path;

/// The recording's file name in the output folder.
pub const RUN_MCAP: &str = "run.mcap";

/// The files of `ispace run`'s plant and controller (`--mcap`), merged into [`RUN_MCAP`]
/// and removed.
pub const PARTS: [&str; 2] = ["plant.mcap", "controller.mcap"];

/// Merge the children's recordings in `out` into `out/run.mcap`; the `recording` section
/// of `summary.json`, with the datagrams joined and those that were not.
pub fn merge(out: &Path, proxy_delays: &Path) -> anyhow::Result<Value> {
    let parts = PARTS.map(|p| out.join(p));
    let inputs: Vec<&Path> = parts.iter().map(|p| p.as_path()).collect();
    let target = out.join(RUN_MCAP);
    let delays = read_delays(&std::fs::read_to_string(proxy_delays).unwrap_or_default());
    let v = join(&inputs, &delays, &target)?;
    for p in &parts {
        let _ = std::fs::remove_file(p);
    }
    Ok(v)
}

/// `ispace merge`: the per-process recordings of a run started by hand, joined into one.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The plant's recording (`plant --mcap`).
    pub plant: std::path::PathBuf,
    /// The controller's recording (`controller --mcap`).
    pub controller: std::path::PathBuf,
    /// The proxy's applied delays (`netem-proxy --record`), if a proxy ran.
    pub proxy_delays: Option<std::path::PathBuf>,
    /// The merged recording.
    #[arg(short, long, value_name = "RUN.mcap")]
    pub out: std::path::PathBuf,
}

/// `ispace merge PLANT.mcap CONTROLLER.mcap [PROXY_DELAYS.csv] -o RUN.mcap`: the join
/// `ispace run` does (each datagram's send and arrival as one message, the proxy's applied
/// delay beside it); prints the `recording` section `summary.json` would hold.
pub fn merge_main(a: MergeArgs) -> anyhow::Result<()> {
    use shell::exit::config_err;
    for p in [&a.plant, &a.controller]
        .into_iter()
        .chain(a.proxy_delays.as_ref())
    {
        if !p.is_file() {
            return Err(config_err(p.display(), "no such file"));
        }
    }
    let delays = match &a.proxy_delays {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| config_err(p.display(), e))?;
            read_delays(&text)
        }
        None => Vec::new(),
    };
    let v = join(
        &[a.plant.as_path(), a.controller.as_path()],
        &delays,
        &a.out,
    )?;
    crate::out::print(&format!("{}\n", serde_json::to_string_pretty(&v)?))?;
    Ok(())
}

/// Merge `inputs` with `delays` into `target`: the `recording` section of `summary.json`.
fn join(inputs: &[&Path], delays: &[DelayRecord], target: &Path) -> anyhow::Result<Value> {
    let m = recording::merge::merge_with_delays(inputs, target, delays)
        .with_context(|| format!("merging {inputs:?} into {}", target.display()))?;
    let mut v = report(&m.summary);
    v["packets_joined"] = json!(m.joined);
    v["packets_sent_only"] = json!(m.sent_only);
    v["packets_received_only"] = json!(m.received_only);
    v["applied_delays"] = json!(m.delays);
    Ok(v)
}

/// The proxy's `--record` lines (`t_s,dir,flow,delay_s,rtt_s`); none without a proxy.
fn read_delays(text: &str) -> Vec<DelayRecord> {
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f.get(i)?.parse::<f64>().ok();
            let dir = match *f.get(1)? {
                "up" => Dir::Up,
                "down" => Dir::Down,
                _ => return None,
            };
            Some(DelayRecord {
                t: num(0)?,
                dir,
                flow: f.get(2)?.parse().ok()?,
                delay: num(3)?,
                rtt: num(4)?,
            })
        })
        .collect()
}

/// A virtual-time run's recording of `resolved` into `path`, its scenario and path written
/// first. The file is made again from its scenario, so its writer skips the CRCs
/// ([`Crcs::Skipped`]).
pub fn start_virtual(path: &Path, resolved: &Resolved) -> anyhow::Result<Recorder> {
    let plant_id = common::plant_core::PlantConfig::default().plant_id;
    let mut rec =
        Recorder::create_with(path, TimeBase::VIRTUAL, resolved.key.clone(), Crcs::Skipped)
            .with_context(|| format!("creating {}", path.display()))?;
    rec.scenario(&resolved.scenario.to_toml())?;
    rec.path(plant_id, 0.0, &resolved.path)?;
    Ok(rec)
}

/// The `recording` section of `summary.json`.
pub fn report(r: &RecordSummary) -> Value {
    json!({
        "file": RUN_MCAP,
        "messages": r.messages,
        "total": r.total,
        "bytes": r.bytes,
        "undecodable": r.undecodable,
    })
}
