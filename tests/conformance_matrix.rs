//! The mutation matrices of `ispace conformance`: our controller with one documented flaw
//! at a time (`controller --fault NAME`, controller/src/fault.rs), and our plant likewise
//! (`plant --fault NAME`, plant/src/fault.rs). Each
//! mutant fails its own case with that case's own detail (not a generic "too few
//! answers"), and every other case it fails is listed as downstream of its flaw. The
//! matrix (case x mutant) is generated into docs/PROTOCOL.md §18: the test fails when the
//! file's differs from the run's, and `ISPACE_WRITE_MATRIX=1` rewrites it.

use ispace_integration::{bin, controller, plant};
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::BufRead;
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Command, Stdio};

/// A mutant: its fault, the case that must catch it, a phrase of that case's detail, and
/// the cases downstream of the flaw (which may fail with it).
struct Mutant {
    fault: &'static str,
    own: &'static str,
    detail: &'static str,
    downstream: &'static [&'static str],
    /// Run with a key (the peer and the tester share it): the keyed cases apply.
    keyed: bool,
}

const MUTANTS: [Mutant; 12] = [
    Mutant {
        fault: "reply-seq-repeats",
        own: "reply.seq",
        detail: "reply seqs not rising",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "zero-processing-time",
        own: "timestamps",
        detail: "t3 - t2 is 0",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "answers-twice",
        own: "answer.once",
        detail: "a second answer",
        downstream: &["answer.every"],
        keyed: false,
    },
    Mutant {
        fault: "no-done",
        own: "done.flag",
        detail: "at the goal",
        downstream: &["done.repeat"],
        keyed: false,
    },
    Mutant {
        fault: "done-everywhere",
        own: "done.flag",
        detail: "FLAG_DONE at the start pose",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "amplifies",
        own: "amplification.budget",
        detail: "samples applying nothing",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "ignores-plant-id",
        own: "session.plant_id",
        detail: "beside plant 1 on one address",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "no-stale-check",
        own: "stale.sample",
        detail: "answered it",
        downstream: &["duplicate.sample", "stale.seq_jump"],
        keyed: false,
    },
    Mutant {
        fault: "refuses-gaps",
        own: "resend.fresh_sample",
        detail: "were lost: no answer",
        // The session's numbering after the refused sample.
        downstream: &["stale.sample", "duplicate.sample"],
        keyed: false,
    },
    Mutant {
        fault: "waits-for-applied",
        own: "answer.every",
        detail: "sent back to back were answered as",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "accepts-bad-tag",
        own: "auth.bad_tag",
        detail: "a flipped tag bit answered",
        downstream: &[],
        keyed: true,
    },
    Mutant {
        fault: "no-replay-window",
        own: "auth.replay",
        detail: "answered it",
        downstream: &["cookie.replay_elsewhere"],
        keyed: true,
    },
];

const PLANT_MUTANTS: [Mutant; 6] = [
    Mutant {
        fault: "ignores-done",
        own: "done.stop",
        detail: "after FLAG_DONE",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "header-seq-repeats",
        own: "header.seq",
        detail: "followed by",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "sample-seq-from-two",
        own: "sample_seq.first",
        detail: "numbered 2, not 1",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "resend-reuses-sample",
        own: "resend",
        detail: "a resend is a fresh sample",
        // A sample number repeated under a new header seq.
        downstream: &["header.seq"],
        keyed: false,
    },
    Mutant {
        fault: "no-watchdog",
        own: "watchdog",
        detail: "with no command since",
        downstream: &[],
        keyed: false,
    },
    Mutant {
        fault: "samples-every-tick",
        own: "stop_and_wait",
        detail: "before any resend timeout",
        // Every case that reads a refusal from the sample it leaves outstanding.
        downstream: &[
            "timestamps",
            "command.applied",
            "stale.command",
            "duplicate.command",
            "echo.mismatch",
            "echo.unknown_sample",
            "epoch.wrong",
            "plant_id.wrong",
            "malformed.too_short",
            "malformed.too_long",
            "malformed.bad_magic",
            "malformed.bad_version",
            "malformed.unknown_kind",
            "malformed.bad_length",
            "malformed.malformed",
            "malformed.non_finite",
            "malformed.out_of_range",
            "malformed.wrong_kind",
            "auth.sealed_without_key",
            "reference.malformed",
        ],
        keyed: false,
    },
];

const BEGIN: &str = "<!-- mutation matrix: generated by tests/conformance_matrix.rs -->";
const END: &str = "<!-- end of the mutation matrix -->";
const PLANT_BEGIN: &str =
    "<!-- plant mutation matrix: generated by tests/conformance_matrix.rs -->";
const PLANT_END: &str = "<!-- end of the plant mutation matrix -->";

const KEY: &str = "mutation matrix key 0123456789abcdef0123\n";

/// The key file both ends of a keyed run read.
fn key_file() -> String {
    let k = ispace_integration::scratch("conformance_matrix").join("k.key");
    std::fs::write(&k, KEY).unwrap();
    std::fs::set_permissions(&k, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
    k.display().to_string()
}

/// The tester against our plant (with `--fault`), started once the tester listens.
fn run_plant(fault: Option<&str>, keyed: bool) -> Vec<(String, String, String)> {
    let k = key_file();
    let key: Vec<&str> = if keyed {
        vec!["--key-file", &k]
    } else {
        vec![]
    };
    let mut child = Command::new(bin("ispace"))
        .args(["conformance", "plant", "--listen", "127.0.0.1:0", "--json"])
        .args(&key)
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
    std::thread::spawn(move || lines.for_each(drop));
    // The plant tester checks the stop-and-wait loop's rules (PROTOCOL.md §11.1).
    let mut args = vec!["--path", "turn90", "--loop", "stop-and-wait"];
    args.extend(&key);
    if let Some(f) = fault {
        args.extend(["--fault", f]);
    }
    let _p = plant(&addr.to_string(), "127.0.0.1:0", &args);
    let out = child.wait_with_output().expect("tester output");
    cases(&out.stdout)
}

fn cases(stdout: &[u8]) -> Vec<(String, String, String)> {
    let v: Value = serde_json::from_slice(stdout).expect("tester JSON");
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let s = |k: &str| c[k].as_str().unwrap_or_default().to_string();
            (s("id"), s("result"), s("detail"))
        })
        .collect()
}

/// Case id -> (result, detail), in the tester's order.
fn run(fault: Option<&str>, keyed: bool) -> Vec<(String, String, String)> {
    let k = key_file();
    let key: Vec<&str> = if keyed {
        vec!["--key-file", &k]
    } else {
        vec![]
    };
    // The plant tester checks the stop-and-wait loop's rules (PROTOCOL.md §11.1).
    let mut args = vec!["--path", "turn90", "--loop", "stop-and-wait"];
    args.extend(&key);
    if let Some(f) = fault {
        args.extend(["--fault", f]);
    }
    let (_c, addr) = controller("127.0.0.1:0", &args);
    let out = Command::new(bin("ispace"))
        .args(["conformance", "controller", &addr.to_string()])
        .args(["--path", "turn90", "--json"])
        .args(&key)
        .env_remove("CARGO")
        .output()
        .expect("running ispace conformance controller");
    cases(&out.stdout)
}

#[test]
fn each_controller_mutant_fails_its_own_case_and_only_what_is_downstream_of_it() {
    let _rt = ispace_integration::realtime();
    matrix(&MUTANTS, &run, (BEGIN, END));
}

#[test]
fn each_plant_mutant_fails_its_own_case_and_only_what_is_downstream_of_it() {
    let _rt = ispace_integration::realtime();
    matrix(&PLANT_MUTANTS, &run_plant, (PLANT_BEGIN, PLANT_END));
}

type Cases = Vec<(String, String, String)>;

/// Run the correct peer (unkeyed and keyed) and each mutant, check them, and check (or
/// write) the table between `markers` in docs/PROTOCOL.md.
fn matrix(mutants: &[Mutant], run: &dyn Fn(Option<&str>, bool) -> Cases, markers: (&str, &str)) {
    let (begin, end) = markers;
    let correct = run(None, false);
    let correct_keyed = run(None, true);
    let ids: Vec<String> = correct.iter().map(|c| c.0.clone()).collect();
    let mut columns: Vec<BTreeMap<String, String>> = Vec::new();
    let mut failures = Vec::new();
    for m in mutants {
        let r = run(Some(m.fault), m.keyed);
        for (id, result, detail) in &r {
            if result != "fail" {
                continue;
            }
            if id == m.own {
                if !detail.contains(m.detail) {
                    failures.push(format!(
                        "{}: {id} failed for another reason: {detail}",
                        m.fault
                    ));
                }
            } else if !m.downstream.contains(&id.as_str()) {
                failures.push(format!("{}: {id} failed too: {detail}", m.fault));
            }
        }
        if !r.iter().any(|c| c.0 == m.own && c.1 == "fail") {
            failures.push(format!("{}: its own case {} passed", m.fault, m.own));
        }
        columns.push(r.into_iter().map(|(id, result, _)| (id, result)).collect());
    }
    for (id, result, detail) in correct.iter().chain(&correct_keyed) {
        if result == "fail" {
            failures.push(format!("the correct peer fails {id}: {detail}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");

    // The matrix: pass, FAIL (own case), fail (downstream), n/a.
    let mut t = String::from("| case |");
    for m in mutants {
        t += &format!(" `{}`{} |", m.fault, if m.keyed { " (keyed)" } else { "" });
    }
    t += "\n|---|";
    t += &"---|".repeat(mutants.len());
    t += "\n";
    for id in &ids {
        t += &format!("| `{id}` |");
        for (m, col) in mutants.iter().zip(&columns) {
            let cell = match col.get(id).map(String::as_str) {
                Some("fail") if id == m.own => "**FAIL**",
                Some("fail") => "fail",
                Some("pass") => "pass",
                Some("n/a") => "n/a",
                _ => "-",
            };
            t += &format!(" {cell} |");
        }
        t += "\n";
    }
    let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/PROTOCOL.md");
    let text = std::fs::read_to_string(&doc).unwrap();
    let (a, b) = (
        text.find(begin).expect("matrix markers") + begin.len(),
        text.find(end).expect("matrix markers"),
    );
    let block = format!("\n{t}");
    if std::env::var_os("ISPACE_WRITE_MATRIX").is_some() {
        std::fs::write(&doc, format!("{}{block}{}", &text[..a], &text[b..])).unwrap();
    } else {
        assert_eq!(
            text[a..b],
            block,
            "docs/PROTOCOL.md's mutation matrix is not this run's; ISPACE_WRITE_MATRIX=1 rewrites it"
        );
    }
}
