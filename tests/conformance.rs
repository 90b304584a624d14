//! `ispace conformance` against real peers over loopback: our controller and plant
//! binaries pass every applicable case, keyed and unkeyed; deliberately broken peers
//! (tests/support/broken.rs) fail the cases that check what they break, and every case
//! our binaries pass fails against at least one broken peer, so no case passes
//! vacuously.

use ispace_integration::broken::{BrokenController, BrokenPlant, Flaw, PlantFlaw};
use ispace_integration::{bin, controller, plant, scratch};
use serde_json::Value;
use std::collections::BTreeSet;
use std::io::BufRead;
use std::net::SocketAddr;
use std::process::{Command, Stdio};

const KEY: &str = "conformance test key 0123456789abcdef";

/// A tester's report, and its exit code.
struct Run {
    report: Value,
    code: Option<i32>,
}

impl Run {
    fn with(&self, result: &str) -> BTreeSet<String> {
        self.report["cases"]
            .as_array()
            .expect("cases")
            .iter()
            .filter(|c| c["result"] == result)
            .map(|c| c["id"].as_str().expect("id").to_string())
            .collect()
    }

    fn print(&self, what: &str) {
        eprintln!("--- {what}: exit {:?}", self.code);
        for c in self.report["cases"].as_array().expect("cases") {
            eprintln!(
                "{:5} {:26} {}",
                c["result"].as_str().unwrap_or("?"),
                c["id"].as_str().unwrap_or("?"),
                c["detail"].as_str().unwrap_or("")
            );
        }
    }
}

fn key_file(test: &str) -> String {
    let dir = scratch(test);
    let k = dir.join("k.key");
    std::fs::write(&k, format!("{KEY}\n")).unwrap();
    k.display().to_string()
}

fn parse(stdout: &[u8]) -> Value {
    serde_json::from_slice(stdout)
        .unwrap_or_else(|e| panic!("tester JSON: {e}: {}", String::from_utf8_lossy(stdout)))
}

/// `ispace conformance controller ADDR --path turn90 EXTRA --json`.
fn test_controller(addr: SocketAddr, extra: &[&str]) -> Run {
    let out = Command::new(bin("ispace"))
        .args([
            "conformance",
            "controller",
            &addr.to_string(),
            "--path",
            "turn90",
            "--json",
        ])
        .args(extra)
        .env_remove("CARGO")
        .output()
        .expect("running ispace conformance controller");
    Run {
        report: parse(&out.stdout),
        code: out.status.code(),
    }
}

/// `ispace conformance plant --listen 127.0.0.1:0 --loop stop-and-wait EXTRA --json`, with
/// the plant under test started by `start` once the tester listens.
fn test_plant<T>(extra: &[&str], start: impl FnOnce(SocketAddr) -> T) -> Run {
    let mut child = Command::new(bin("ispace"))
        .args(["conformance", "plant", "--listen", "127.0.0.1:0", "--json"])
        // The broken plants and these expectations are of the stop-and-wait loop.
        .args(["--loop", "stop-and-wait"])
        .args(extra)
        .env_remove("CARGO")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("running ispace conformance plant");
    let stderr = child.stderr.take().expect("stderr");
    let mut lines = std::io::BufReader::new(stderr).lines();
    let addr: SocketAddr = lines
        .by_ref()
        .find_map(|l| l.ok()?.strip_prefix("listening on ")?.trim().parse().ok())
        .expect("the tester's address");
    std::thread::spawn(move || lines.for_each(|l| eprintln!("tester: {}", l.unwrap_or_default())));
    let peer = start(addr);
    let out = child.wait_with_output().expect("tester output");
    drop(peer);
    Run {
        report: parse(&out.stdout),
        code: out.status.code(),
    }
}

fn set(ids: &[&str]) -> BTreeSet<String> {
    ids.iter().map(|s| s.to_string()).collect()
}

/// Our binaries pass: every case passes or does not apply, and exactly these do not.
/// Every case states its own expectation.
fn assert_passes(run: &Run, not_applicable: &[&str]) {
    for c in run.report["cases"].as_array().expect("cases") {
        let e = c["expected"].as_str().unwrap_or("");
        assert!(!e.is_empty() && e != "the rule of its section", "{c}");
    }
    assert_eq!(run.with("fail"), BTreeSet::new(), "{:#}", run.report);
    assert_eq!(run.with("n/a"), set(not_applicable), "{:#}", run.report);
    assert_eq!(run.code, Some(0));
    assert_eq!(run.report["failed"], 0);
    assert_eq!(
        run.report["passed"].as_u64().unwrap() as usize,
        run.with("pass").len()
    );
}

/// `run` failed, with every case of `expected` among its failures.
fn assert_fails(run: &Run, expected: &[&str]) {
    let failed = run.with("fail");
    let missing: Vec<_> = set(expected).difference(&failed).cloned().collect();
    assert!(
        missing.is_empty(),
        "expected failures missing: {missing:?}\n{:#}",
        run.report
    );
    assert_eq!(run.code, Some(1));
}

#[test]
fn against_our_controller_and_broken_ones() {
    let k = key_file("conformance_controller");
    let keyed = ["--key-file", k.as_str()];
    let mut passed = BTreeSet::new();
    let mut caught = BTreeSet::new();
    let stream = ["--middleware", "stream"];
    for extra in [&[][..], &keyed[..], &stream[..]] {
        let (_c, addr) = controller("127.0.0.1:0", &[&["--path", "turn90"], extra].concat());
        let run = test_controller(addr, extra);
        run.print(&format!("our controller {extra:?}"));
        let mut na = vec![];
        if extra != stream {
            na.push("reference.plan");
        }
        if extra == keyed {
            // A keyed controller validates a new address with a cookie first (§20).
            na.extend(["auth.sealed_without_key", "amplification.budget"]);
        } else {
            na.extend([
                "auth.unauthenticated",
                "auth.bad_tag",
                "auth.replay",
                "cookie.replay_elsewhere",
                "cookie.migration",
            ]);
        }
        assert_passes(&run, &na);
        passed.extend(run.with("pass"));
    }
    let key = || Some(proto::auth::Key::from_file_bytes(KEY.as_bytes()).unwrap());
    let broken: [(Flaw, &[&str], &[&str]); 8] = [
        (
            Flaw::Echo,
            &[],
            &[
                "vectors",
                "session.start",
                "malformed.too_short",
                "done.flag",
            ],
        ),
        (
            Flaw::Echo,
            &keyed,
            &[
                "vectors",
                "auth.bad_tag",
                "auth.unauthenticated",
                "auth.replay",
                "cookie.replay_elsewhere",
            ],
        ),
        (Flaw::IgnoresEpochs, &[], &["epoch.new"]),
        (
            Flaw::AcceptsBadTag,
            &keyed,
            &["auth.bad_tag", "cookie.migration"],
        ),
        (
            Flaw::NoEcho,
            &[],
            &["vectors", "session.start", "answer.echo"],
        ),
        // Unkeyed, a sound controller that answers with control packets where the
        // scenario says `stream`.
        (Flaw::AcceptsBadTag, &stream, &["reference.plan"]),
        (Flaw::ShortPlan, &stream, &["reference.plan"]),
        (Flaw::Amplifies, &[], &["amplification.budget"]),
    ];
    for (flaw, extra, expected) in broken {
        let keyed_run = extra == keyed;
        let peer = BrokenController::start(flaw, if keyed_run { key() } else { None });
        let run = test_controller(peer.addr, extra);
        run.print(&format!("{flaw:?} {extra:?}"));
        assert_fails(&run, expected);
        caught.extend(run.with("fail"));
    }
    let vacuous: Vec<_> = passed.difference(&caught).collect();
    assert!(
        vacuous.is_empty(),
        "cases no broken controller fails: {vacuous:?}"
    );
}

#[test]
fn against_our_plant_and_broken_ones() {
    let _rt = ispace_integration::realtime();
    let k = key_file("conformance_plant");
    let keyed = ["--key-file", k.as_str()];
    let mut passed = BTreeSet::new();
    let mut caught = BTreeSet::new();
    let stream = ["--middleware", "stream"];
    for extra in [&[][..], &keyed[..], &stream[..]] {
        let run = test_plant(extra, |addr| {
            let to = addr.to_string();
            // The plant tester checks the stop-and-wait loop's rules (PROTOCOL.md §11.1).
            let lp = ["--path", "turn90", "--loop", "stop-and-wait"];
            plant(&to, "127.0.0.1:0", &[&lp[..], extra].concat())
        });
        run.print(&format!("our plant {extra:?}"));
        // The periodic loop's case (§11.5); our plant in that loop is the mutation
        // matrix's correct periodic run (tests/conformance_matrix.rs).
        let mut na = vec!["periodic.sampling", "goal"];
        if extra != stream {
            na.push("reference.applied");
        }
        if extra == keyed {
            na.push("auth.sealed_without_key");
        } else {
            na.extend(["auth.unauthenticated", "auth.bad_tag", "auth.replay"]);
        }
        assert_passes(&run, &na);
        passed.extend(run.with("pass"));
    }
    let key = || Some(proto::auth::Key::from_file_bytes(KEY.as_bytes()).unwrap());
    let refusals = [
        "stale.command",
        "echo.mismatch",
        "echo.unknown_sample",
        "epoch.wrong",
        "plant_id.wrong",
        "malformed.bad_magic",
        "malformed.bad_version",
        "malformed.unknown_kind",
        "malformed.bad_length",
        "malformed.wrong_kind",
    ];
    let broken: [(PlantFlaw, &[&str], Vec<&str>); 4] = [
        (
            PlantFlaw::Naive,
            &[],
            [
                &[
                    "stop_and_wait",
                    "timestamps",
                    "reference.malformed",
                    "watchdog",
                    "done.stop",
                    "auth.sealed_without_key",
                ][..],
                &refusals,
            ]
            .concat(),
        ),
        (
            PlantFlaw::Naive,
            &keyed,
            vec!["auth.unauthenticated", "auth.bad_tag", "auth.replay"],
        ),
        // It applies a reference packet's command for now, not its plan, and takes
        // malformed ones.
        (
            PlantFlaw::Naive,
            &stream,
            vec!["reference.applied", "reference.malformed"],
        ),
        (
            PlantFlaw::Sloppy,
            &[],
            vec![
                "sample_seq.first",
                "session.start",
                "resend",
                "command.applied",
                "header.seq",
                "malformed.too_short",
                "done.stop",
            ],
        ),
    ];
    for (flaw, extra, expected) in broken {
        let keyed_run = extra == keyed;
        let run = test_plant(extra, |addr| {
            BrokenPlant::start(flaw, addr, if keyed_run { key() } else { None })
        });
        run.print(&format!("{flaw:?} {extra:?}"));
        assert_fails(&run, &expected);
        caught.extend(run.with("fail"));
    }
    let vacuous: Vec<_> = passed.difference(&caught).collect();
    assert!(
        vacuous.is_empty(),
        "cases no broken plant fails: {vacuous:?}"
    );
}

/// A bad configuration is one error line and exit 2.
#[test]
fn bad_configuration_is_one_line_and_exit_2() {
    let dir = scratch("conformance_config");
    let short = dir.join("short.key");
    std::fs::write(&short, "too short\n").unwrap();
    let s = short.display().to_string();
    for args in [
        &["conformance", "controller", "127.0.0.1:9", "--key-file", &s][..],
        &["conformance", "controller", "no-such-host.invalid:9"],
        &["conformance", "plant", "--listen", "127.0.0.1:notaport"],
        &[
            "conformance",
            "controller",
            "127.0.0.1:9",
            "--path",
            "no-such-path",
        ],
    ] {
        let line = ispace_integration::config_error_line("ispace", args);
        assert!(line.starts_with("ispace: error: "), "{args:?}: {line}");
    }
}

/// With nothing at the address, the report is one line saying so, not a FAIL per case;
/// a FAIL line says what was expected; `--help` lists only the flags that apply.
#[test]
fn nothing_listening_is_one_line_and_help_lists_only_what_applies() {
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap().to_string();
    let out = Command::new(bin("ispace"))
        .args(["conformance", "controller", &addr])
        .env_remove("CARGO")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(
        lines[0].starts_with("FAIL  reachable")
            && lines[0].contains(&format!("nothing answers at {addr}"))
            && lines[0].contains("; expected: an answer to a sample from the address under test"),
        "{text}"
    );
    assert_eq!(
        lines[1],
        "total: 0 passed, 1 failed, 0 not applicable, of 1 cases"
    );
    assert_eq!(out.status.code(), Some(1));
    drop(silent);
    for role in ["controller", "plant"] {
        let out = Command::new(bin("ispace"))
            .args(["conformance", role, "--help"])
            .env_remove("CARGO")
            .output()
            .unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        for flag in [
            "--key-file",
            "--path",
            "--goal-radius",
            "--middleware",
            "--scenario",
            "--json",
        ] {
            assert!(help.contains(flag), "{role}: no {flag}: {help}");
        }
        for flag in [
            "--loss",
            "--gilbert",
            "--extra-delay",
            "--watchdog",
            "--tracker",
        ] {
            assert!(
                !help.contains(flag),
                "{role}: {flag} does not apply: {help}"
            );
        }
    }
}
