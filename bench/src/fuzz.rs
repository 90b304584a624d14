//! `ispace fuzz` at full size: `n` mutated datagrams (10^6 by default) against the
//! controller (unkeyed, stop-and-wait) and against the plant (keyed, periodic), each a
//! process. The figures: datagrams sent and their rate, the process's resident memory
//! after the fuzzing against its own before (the baseline of the same run), every
//! datagram accounted for in its report, and the valid session after (docs/PROTOCOL.md
//! §18, "Fuzzing").

use crate::util::{self, Row};
use std::path::Path;
use std::process::{Command, Stdio};

const KEY: &str = "bench fuzz key: 0123456789abcdef0123456789abcdef\n";

/// Mutants per round towards the plant, and its period: a round per period, so 10^6
/// mutants take about 80 s rather than 3.5 minutes at 10 ms and 48.
const PLANT_BURST: &str = "64";
const PLANT_PERIOD: &str = "0.005";

fn fuzz(args: &[&str]) -> anyhow::Result<serde_json::Value> {
    let out = Command::new(util::bin("ispace"))
        .arg("fuzz")
        .args(args)
        .arg("--json")
        .env("RUST_LOG", "warn")
        .stderr(Stdio::inherit())
        .output()?;
    serde_json::from_slice(&out.stdout)
        .map_err(|e| anyhow::anyhow!("fuzz JSON: {e}: {}", String::from_utf8_lossy(&out.stdout)))
}

fn row(v: &serde_json::Value) -> Row {
    let rss = &v["rss"];
    let failures = v["failures"].as_array().map_or(1, Vec::len);
    Row::new(
        &format!(
            "fuzz {} ({}, {}): {} mutants, {} datagrams sent at {:.0}/s; accounted {} ({} dropped by the kernel); valid session after {} (J {:.3}); failures {}",
            v["target"].as_str().unwrap_or("?"),
            v["loop"].as_str().unwrap_or("?"),
            if v["keyed"].as_bool() == Some(true) { "keyed" } else { "unkeyed" },
            v["mutants"],
            v["sent"],
            v["datagrams_per_s"].as_f64().unwrap_or(0.0),
            v["accounted"],
            v["peer_kernel_drops"],
            v["valid_after"]["completed"],
            v["valid_after"]["j"].as_f64().unwrap_or(f64::NAN),
            failures
        ),
        "0 exits, RSS growth < 1024 kB",
        format!(
            "RSS {} kB at the end, {} kB at most (growth {} kB after the warm-up)",
            rss["end_kb"], rss["max_kb"], rss["growth_kb"]
        ),
        format!("{} kB before, {} kB warm", rss["start_kb"], rss["warm_kb"]),
    )
    .pass(failures == 0)
}

pub fn run(n: u64) -> anyhow::Result<Vec<Row>> {
    let dir = util::scratch("fuzz")?;
    let n = n.to_string();
    Ok(vec![
        row(&against_controller(&dir, &n)?),
        row(&against_plant(&dir, &n)?),
    ])
}

/// `n` mutants against an unkeyed stop-and-wait controller process: the fuzzer's JSON.
fn against_controller(dir: &Path, n: &str) -> anyhow::Result<serde_json::Value> {
    let report = dir.join("controller.json");
    let mut cmd = Command::new(util::controller_bin());
    cmd.args(["--listen", "127.0.0.1:0", "--path", "turn90"])
        .arg("--report-json")
        .arg(&report);
    let mut server = util::spawn_server(cmd)?;
    let (pid, addr) = (server.child.id().to_string(), server.addr.to_string());
    let r = report.display().to_string();
    let v = fuzz(&[
        "controller",
        &addr,
        "--path",
        "turn90",
        "--datagrams",
        n,
        "--pid",
        &pid,
        "--report",
        &r,
    ]);
    let _ = server.child.kill();
    let _ = server.child.wait();
    v
}

/// `n` mutants against a keyed periodic plant process: the fuzzer's JSON.
fn against_plant(dir: &Path, n: &str) -> anyhow::Result<serde_json::Value> {
    let key = dir.join("k.key");
    std::fs::write(&key, KEY)?;
    std::fs::set_permissions(&key, std::os::unix::fs::PermissionsExt::from_mode(0o600))?;
    let k = key.display().to_string();
    let summary = dir.join("plant.json");
    let s = summary.display().to_string();
    let at = std::net::UdpSocket::bind("127.0.0.1:0")?
        .local_addr()?
        .to_string();
    let cfg = [
        "--path",
        "turn90",
        "--loop",
        "periodic",
        "--key-file",
        &k,
        "--period",
        PLANT_PERIOD,
    ];
    let mut plant = Command::new(util::bin("plant"))
        .args([
            "--controller",
            &at,
            "--bind",
            "127.0.0.1:0",
            "--summary-json",
            &s,
        ])
        .args(cfg)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()?;
    let pid = plant.id().to_string();
    let v = fuzz(
        &[
            &[
                "plant",
                "--listen",
                &at,
                "--datagrams",
                n,
                "--burst",
                PLANT_BURST,
            ][..],
            &["--pid", &pid, "--report", &s],
            &cfg,
        ]
        .concat(),
    );
    let _ = plant.kill();
    let _ = plant.wait();
    v
}
