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
    /// Run with `--middleware stream` (both ends): the reference packet's cases apply.
    stream: bool,
    /// Run with `--loop periodic` (both ends): the periodic loop's cases apply.
    periodic: bool,
    /// The plant tester run with `--to-goal`: the plant's own goal check applies.
    goal: bool,
}

/// A mutant caught by a datagram its flaw takes: the case's own "answered it" (controller)
/// or "released it" (plant: the outstanding sample released at once), and nothing
/// downstream.
const fn takes(fault: &'static str, own: &'static str, detail: &'static str) -> Mutant {
    Mutant {
        fault,
        own,
        detail,
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    }
}

/// [`takes`], run with a key.
const fn keyed(fault: &'static str, own: &'static str, detail: &'static str) -> Mutant {
    Mutant {
        keyed: true,
        ..takes(fault, own, detail)
    }
}

const MUTANTS: [Mutant; 34] = [
    takes(
        "checks-reported-rtt",
        "vectors",
        "the sensor vector of §17 sent",
    ),
    Mutant {
        // The first answers of the later sessions.
        downstream: &["epoch.new", "session.plant_id", "done.flag"],
        ..takes(
            "pads-first-answer",
            "session.start",
            "bytes received, a control packet has",
        )
    },
    Mutant {
        // The vector's sample is taken before it is sent, too.
        downstream: &["vectors"],
        ..takes(
            "echoes-send-time",
            "answer.echo",
            "does not echo the sample",
        )
    },
    takes("answers-duplicates", "duplicate.sample", "answered it"),
    takes("accepts-far-jumps", "stale.seq_jump", "answered it"),
    Mutant {
        // Every later first answer in a new epoch (the first session follows the vector's).
        downstream: &["session.start", "session.plant_id", "done.flag"],
        ..takes("stale-epoch-first", "epoch.new", "sample 1 of a new epoch")
    },
    keyed("takes-old-epoch", "epoch.old", "answered it"),
    takes("takes-too-short", "malformed.too_short", "answered it"),
    takes("takes-too-long", "malformed.too_long", "answered it"),
    takes("takes-bad-magic", "malformed.bad_magic", "answered it"),
    takes("takes-bad-version", "malformed.bad_version", "answered it"),
    takes(
        "takes-unknown-kind",
        "malformed.unknown_kind",
        "answered it",
    ),
    takes("takes-bad-length", "malformed.bad_length", "answered it"),
    takes("takes-non-finite", "malformed.non_finite", "answered it"),
    takes(
        "takes-out-of-range",
        "malformed.out_of_range",
        "answered it",
    ),
    takes("takes-wrong-kind", "malformed.wrong_kind", "answered it"),
    keyed(
        "takes-unauthenticated",
        "auth.unauthenticated",
        "answered it",
    ),
    takes(
        "takes-sealed-without-key",
        "auth.sealed_without_key",
        "answered it",
    ),
    keyed(
        "answers-replay-elsewhere",
        "cookie.replay_elsewhere",
        "from a second address, answered",
    ),
    keyed(
        "migrates-without-cookie",
        "cookie.migration",
        "answered at once, without a cookie",
    ),
    takes("done-once", "done.repeat", "after FLAG_DONE"),
    Mutant {
        stream: true,
        ..takes(
            "short-plans",
            "reference.plan",
            "before its answer came back",
        )
    },
    Mutant {
        fault: "reply-seq-repeats",
        own: "reply.seq",
        detail: "reply seqs not rising",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "zero-processing-time",
        own: "timestamps",
        detail: "t3 - t2 is 0",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "answers-twice",
        own: "answer.once",
        detail: "a second answer",
        downstream: &["answer.every"],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "no-done",
        own: "done.flag",
        detail: "at the goal",
        downstream: &["done.repeat"],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "done-everywhere",
        own: "done.flag",
        detail: "FLAG_DONE at the start pose",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "amplifies",
        own: "amplification.budget",
        detail: "samples applying nothing",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "ignores-plant-id",
        own: "session.plant_id",
        detail: "beside plant 1 on one address",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "no-stale-check",
        own: "stale.sample",
        detail: "answered it",
        downstream: &["duplicate.sample", "stale.seq_jump"],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "refuses-gaps",
        own: "resend.fresh_sample",
        detail: "were lost: no answer",
        // The session's numbering after the refused sample.
        downstream: &["stale.sample", "duplicate.sample"],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "waits-for-applied",
        own: "answer.every",
        detail: "sent back to back were answered as",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "accepts-bad-tag",
        own: "auth.bad_tag",
        detail: "a flipped tag bit answered",
        downstream: &[],
        keyed: true,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "no-replay-window",
        own: "auth.replay",
        detail: "answered it",
        downstream: &["cookie.replay_elsewhere"],
        keyed: true,
        stream: false,
        periodic: false,
        goal: false,
    },
];

const PLANT_MUTANTS: [Mutant; 33] = [
    takes(
        "reports-rtt-unanswered",
        "session.start",
        "before any answer",
    ),
    takes(
        "stamps-at-sampling",
        "timestamps",
        "not stamped as the datagram leaves",
    ),
    Mutant {
        // Its round trip, and the late answer to the sample it dropped, which the stale
        // case sends and which is then not stale.
        downstream: &["timestamps", "stale.command"],
        ..takes(
            "drops-late-commands",
            "command.applied",
            "not the answer to",
        )
    },
    Mutant {
        // A repeated answer answers an older sample.
        downstream: &["duplicate.command"],
        ..takes("takes-stale-commands", "stale.command", "released it")
    },
    takes(
        "takes-duplicates",
        "duplicate.command",
        "after the repeated answer",
    ),
    takes("ignores-echo-time", "echo.mismatch", "released it"),
    takes("takes-unknown-sample", "echo.unknown_sample", "released it"),
    takes("ignores-epoch", "epoch.wrong", "released it"),
    takes("ignores-plant-id", "plant_id.wrong", "released it"),
    takes("takes-too-short", "malformed.too_short", "released it"),
    takes("takes-too-long", "malformed.too_long", "released it"),
    takes("takes-bad-magic", "malformed.bad_magic", "released it"),
    takes("takes-bad-version", "malformed.bad_version", "released it"),
    takes(
        "takes-unknown-kind",
        "malformed.unknown_kind",
        "released it",
    ),
    takes("takes-bad-length", "malformed.bad_length", "released it"),
    takes("takes-malformed", "malformed.malformed", "released it"),
    takes("takes-non-finite", "malformed.non_finite", "released it"),
    takes(
        "takes-out-of-range",
        "malformed.out_of_range",
        "released it",
    ),
    takes("takes-wrong-kind", "malformed.wrong_kind", "released it"),
    keyed(
        "takes-unauthenticated",
        "auth.unauthenticated",
        "released it",
    ),
    keyed("accepts-bad-tag", "auth.bad_tag", "released it"),
    keyed("no-replay-window", "auth.replay", "released it"),
    takes(
        "takes-sealed-without-key",
        "auth.sealed_without_key",
        "released it",
    ),
    takes("takes-bad-reference", "reference.malformed", "released it"),
    Mutant {
        stream: true,
        ..takes(
            "ignores-plan",
            "reference.applied",
            "not the plan's feed-forward",
        )
    },
    Mutant {
        periodic: true,
        goal: false,
        ..takes(
            "waits-for-answers",
            "periodic.sampling",
            "with no answer between",
        )
    },
    Mutant {
        fault: "ignores-done",
        own: "done.stop",
        detail: "after FLAG_DONE",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "goal-radius-tenth",
        own: "goal",
        detail: "no end of run at the goal",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: true,
    },
    Mutant {
        fault: "header-seq-repeats",
        own: "header.seq",
        detail: "followed by",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "sample-seq-from-two",
        own: "sample_seq.first",
        detail: "numbered 2, not 1",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "resend-reuses-sample",
        own: "resend",
        detail: "a resend is a fresh sample",
        // A sample number repeated under a new header seq.
        downstream: &["header.seq"],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
    },
    Mutant {
        fault: "no-watchdog",
        own: "watchdog",
        detail: "with no command since",
        downstream: &[],
        keyed: false,
        stream: false,
        periodic: false,
        goal: false,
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
        stream: false,
        periodic: false,
        goal: false,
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
fn run_plant(fault: Option<&str>, setup: Setup) -> Vec<(String, String, String)> {
    let Setup {
        keyed,
        stream,
        periodic,
        goal,
    } = setup;
    let k = key_file();
    let mut key: Vec<&str> = if keyed {
        vec!["--key-file", &k]
    } else {
        vec![]
    };
    if stream {
        key.extend(["--middleware", "stream"]);
    }
    // Both ends in the same loop: the periodic one, or the stop-and-wait loop the cases
    // were written for (the default is periodic).
    key.extend([
        "--loop",
        if periodic {
            "periodic"
        } else {
            "stop-and-wait"
        },
    ]);
    let mut child = Command::new(bin("ispace"))
        .args(["conformance", "plant", "--listen", "127.0.0.1:0", "--json"])
        .args(["--path", "turn90"])
        .args(goal.then_some("--to-goal"))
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
    let mut args = vec!["--path", "turn90"];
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
fn run(fault: Option<&str>, setup: Setup) -> Vec<(String, String, String)> {
    let Setup {
        keyed,
        stream,
        periodic,
        goal: _,
    } = setup;
    let k = key_file();
    let mut key: Vec<&str> = if keyed {
        vec!["--key-file", &k]
    } else {
        vec![]
    };
    if stream {
        key.extend(["--middleware", "stream"]);
    }
    // Both ends in the same loop: the periodic one, or the stop-and-wait loop the cases
    // were written for (the default is periodic).
    key.extend([
        "--loop",
        if periodic {
            "periodic"
        } else {
            "stop-and-wait"
        },
    ]);
    let mut args = vec!["--path", "turn90"];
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
/// How a run is set up: with a key, with `stream`, in the periodic loop, ending at the goal.
#[derive(Clone, Copy, Default)]
struct Setup {
    keyed: bool,
    stream: bool,
    periodic: bool,
    goal: bool,
}

fn matrix(mutants: &[Mutant], run: &dyn Fn(Option<&str>, Setup) -> Cases, markers: (&str, &str)) {
    let (begin, end) = markers;
    let setup = |keyed, stream, periodic, goal| Setup {
        keyed,
        stream,
        periodic,
        goal,
    };
    let correct = run(None, Setup::default());
    let correct_keyed = run(None, setup(true, false, false, false));
    let correct_stream = run(None, setup(false, true, false, false));
    let correct_periodic = run(None, setup(false, false, true, false));
    // The goal's ending, where a mutant needs it (the plant tester's --to-goal).
    let correct_goal = if mutants.iter().any(|m| m.goal) {
        run(None, setup(false, false, false, true))
    } else {
        Vec::new()
    };
    let ids: Vec<String> = correct.iter().map(|c| c.0.clone()).collect();
    let mut columns: Vec<BTreeMap<String, String>> = Vec::new();
    let mut failures = Vec::new();
    for m in mutants {
        let r = run(Some(m.fault), setup(m.keyed, m.stream, m.periodic, m.goal));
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
    let correct_runs = [
        &correct_keyed,
        &correct_stream,
        &correct_periodic,
        &correct_goal,
    ];
    for (id, result, detail) in correct.iter().chain(correct_runs.into_iter().flatten()) {
        if result == "fail" {
            failures.push(format!("the correct peer fails {id}: {detail}"));
        }
    }
    // Every case is some mutant's own: a case no flaw of ours fails would pass vacuously.
    for id in &ids {
        if !mutants.iter().any(|m| m.own == id) {
            failures.push(format!("{id}: no mutant has it as its own case"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");

    // The matrix: pass, FAIL (own case), fail (downstream), n/a.
    let mut t = String::from("| case |");
    for m in mutants {
        let setup = match (m.keyed, m.stream, m.periodic, m.goal) {
            (true, ..) => " (keyed)",
            (_, true, ..) => " (stream)",
            (_, _, true, _) => " (periodic)",
            (.., true) => " (to goal)",
            _ => "",
        };
        t += &format!(" `{}`{setup} |", m.fault);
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
