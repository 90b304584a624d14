//! The twin test: one configuration on one delay trace, run both over real sockets
//! (`ispace run`: three OS processes, the proxy replaying the trace in real time) and in
//! virtual time (`ispace sim`), agrees on J within 10 %.
//!
//! The trace is 400 RTTs drawn from the builtin iSpace histogram with a fixed seed
//! (`common::rtt`). The configuration is `gsm+`, where the loop is best damped, so the
//! real run's scheduling noise (the VM stalls vCPUs for 1-30 ms several times a second)
//! moves J by a few per cent, not chaotically: measured here, sim J 1.217 against real
//! 1.295, 1.235 and 1.230 (the plain GSM's real J spread 2.45-3.16 around sim 2.77, beyond
//! 10 %).

use common::rtt::{RttModel, RttSpec};
use ispace_integration::{ispace_run, majority_of, read_json, scratch};
use std::process::Command;

fn write_trace(path: &std::path::Path) {
    let mut model = RttModel::new(&RttSpec::BuiltinIspace, None, 2026, 0.0).unwrap();
    let mut text = String::from("rtt_s\n");
    for _ in 0..400 {
        text.push_str(&format!("{:.6}\n", model.next_rtt()));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn real_sockets_and_virtual_time_agree_on_j() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("twin");
    let trace = dir.join("trace.txt");
    write_trace(&trace);
    let rtt = format!("trace:{}", trace.display());
    let args = ["--rtt", rtt.as_str(), "--middleware", "gsm+"];
    let sim_dir = dir.join("sim");
    let out = Command::new(ispace_integration::bin("ispace"))
        .arg("sim")
        .args(args)
        .arg("--out")
        .arg(&sim_dir)
        .arg("--quiet")
        .env_remove("CARGO")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sim = read_json(&sim_dir.join("summary.json"));
    assert_eq!(sim["reached_goal"], true, "{sim}");
    let js = sim["j"].as_f64().unwrap();
    // Real time on this VM is noisy: a majority of 3 real runs must agree within 10 % (the
    // test stops at 2 agreeing or 2 not); every run must complete the path. A first-success
    // retry would pass a loop that disagrees two times in three.
    majority_of("twin", 3, |attempt| {
        let real = ispace_run(&dir.join(format!("real{attempt}")), &args);
        assert_eq!(real["reached_goal"], true, "{real}");
        let jr = real["j"].as_f64().unwrap();
        let rel = (jr - js).abs() / js;
        eprintln!(
            "twin attempt {attempt}: real J {jr:.4} (J1 {:.4}, J2 {:.3}) sim J {js:.4} (J1 {:.4}, J2 {:.3}) diff {:.1} %",
            real["j1"], real["j2"], sim["j1"], sim["j2"], rel * 100.0
        );
        if rel < 0.10 {
            Ok(())
        } else {
            Err(format!(
                "real J {jr:.4} and simulated J {js:.4} differ by {:.1} % (> 10 %)",
                rel * 100.0
            ))
        }
    });
}
