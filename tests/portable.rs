//! A run carried to another folder and a run started by hand: `ispace scenario --bundle DIR`
//! holds the scenario with its files beside it (never the key), and replays from wherever
//! the folder goes; `ispace merge` joins the recordings of three processes started by hand
//! as `ispace run` joins its children's.

use ispace_integration::{bin, controller, proxy, read_json, run_bin, scratch};
use recording::read::read;

#[test]
fn a_bundled_scenario_replays_from_another_folder_without_its_key_copied() {
    let dir = scratch("portable_bundle");
    let src = dir.join("src");
    std::fs::create_dir_all(&src).unwrap();
    std::fs::write(src.join("law.txt"), "rtt_s\n0.05\n0.06\n0.055\n").unwrap();
    std::fs::write(src.join("k.key"), "0123456789abcdef0123456789abcdef\n").unwrap();
    let law = format!("trace:{}", src.join("law.txt").display());
    let key = src.join("k.key").display().to_string();
    let bundle = dir.join("bundle");
    let out = run_bin(
        "ispace",
        &[
            "scenario",
            "--path",
            "turn90",
            "--rtt",
            &law,
            "--key-file",
            &key,
            "--bundle",
            &bundle.display().to_string(),
        ],
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(said.contains("the key file is not copied"), "{said}");
    let toml = std::fs::read_to_string(bundle.join("scenario.toml")).unwrap();
    assert!(toml.contains("rtt = \"trace:law.txt\""), "{toml}");
    assert!(toml.contains("key_file = \"k.key\""), "{toml}");
    assert!(bundle.join("law.txt").is_file());
    assert!(!bundle.join("k.key").exists(), "the key was copied");
    // Moved elsewhere, with the key put beside it by hand: the run replays.
    let moved = dir.join("elsewhere");
    std::fs::rename(&bundle, &moved).unwrap();
    std::fs::remove_dir_all(&src).unwrap();
    let scenario = moved.join("scenario.toml").display().to_string();
    let o = dir.join("o").display().to_string();
    let without_key = run_bin("ispace", &["sim", "--scenario", &scenario, "--out", &o]);
    assert_eq!(
        without_key.status.code(),
        Some(2),
        "a missing key is a configuration error"
    );
    std::fs::write(moved.join("k.key"), "0123456789abcdef0123456789abcdef\n").unwrap();
    let run = run_bin(
        "ispace",
        &["sim", "--scenario", &scenario, "--out", &o, "--quiet"],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let s = read_json(&dir.join("o").join("summary.json"));
    assert_eq!(
        (&s["completed"], &s["path"]),
        (&true.into(), &"turn90".into()),
        "{s}"
    );
    // The run's own output folder is portable the same way: the law beside it.
    let again = std::fs::read_to_string(dir.join("o").join("scenario.toml")).unwrap();
    assert!(again.contains("rtt = \"trace:law.txt\""), "{again}");
    assert!(dir.join("o").join("law.txt").is_file());
}

#[test]
fn three_processes_by_hand_merge_into_one_recording() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("portable_merge");
    let f = |n: &str| dir.join(n).display().to_string();
    let flags = ["--path", "turn90", "--rtt", "const:0.05"];
    let (mut ctrl, ctrl_addr) = controller(
        "127.0.0.1:0",
        &[&flags[..], &["--mcap", &f("controller.mcap")]].concat(),
    );
    let (mut px, px_addr) = proxy(
        "127.0.0.1:0",
        &ctrl_addr.to_string(),
        &[&flags[..], &["--record", &f("proxy_delays.csv")]].concat(),
    );
    let plant = run_bin(
        "plant",
        &[
            &flags[..],
            &[
                "--controller",
                &px_addr.to_string(),
                "--bind",
                "127.0.0.1:0",
                "--mcap",
                &f("plant.mcap"),
                "--summary-json",
                &f("plant.json"),
            ],
        ]
        .concat(),
    );
    assert!(
        plant.status.success(),
        "{}",
        String::from_utf8_lossy(&plant.stderr)
    );
    assert!(px.terminate().success());
    assert!(ctrl.terminate().success());
    let out = std::process::Command::new(bin("ispace"))
        .args([
            "merge",
            &f("plant.mcap"),
            &f("controller.mcap"),
            &f("proxy_delays.csv"),
        ])
        .args(["-o", &f("run.mcap")])
        .env_remove("CARGO")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let s = read_json(&dir.join("plant.json"));
    let (samples, applied) = (
        s["samples"].as_u64().unwrap(),
        s["commands_applied"].as_u64().unwrap(),
    );
    // Every sample and every command applied has both its ends in one message, but for the
    // samples still in flight at the end (one round trip of them in the periodic loop).
    let joined = v["packets_joined"].as_u64().unwrap();
    let in_flight = v["packets_sent_only"].as_u64().unwrap();
    assert!(in_flight <= 6, "{v}");
    assert!(joined + in_flight >= samples - 1 + applied, "{v} for {s}");
    let delays = v["applied_delays"].as_u64().unwrap();
    // One per datagram forwarded: each sample, and each reply (those still on their way
    // when the plant ended were not applied).
    assert!(
        delays >= applied && delays <= samples + applied + in_flight + 1,
        "{v}"
    );
    let r = read(&dir.join("run.mcap")).unwrap();
    assert_eq!(r.messages.len() as u64, v["total"].as_u64().unwrap());
    assert!(dir.join("plant.mcap").exists(), "the inputs stay");
    // A missing input is one configuration error.
    let bad = run_bin(
        "ispace",
        &[
            "merge",
            &f("nope.mcap"),
            &f("controller.mcap"),
            "-o",
            &f("x.mcap"),
        ],
    );
    assert_eq!(bad.status.code(), Some(2));
}
