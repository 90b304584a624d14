//! Safe files under attack (docs/RELIABILITY.md, "Under attack"): every output a binary
//! writes, replaced beforehand by a symbolic link to a file outside the output folder,
//! leaves that file untouched; and an input file named where another kind of file is
//! expected is refused (exit 2) with a line number and a reason, never its content.

use ispace_integration::{bin, controller, scratch, Proc};
use std::os::unix::fs::symlink;
use std::path::Path;
use std::process::{Command, Output};

/// What a file outside the output folder holds before and after.
const KEPT: &str = "outside the output folder\n";
/// The content an input file must not leak.
const SECRET: &str = "SECRET";

fn run(program: &str, args: &[&str]) -> Output {
    Command::new(bin(program))
        .args(args)
        .env_remove("CARGO")
        .env("RUST_LOG", "warn")
        .output()
        .unwrap_or_else(|e| panic!("running {program}: {e}"))
}

/// `names` in `dir`, each a link to a file of `outside` holding [`KEPT`].
fn links(dir: &Path, outside: &Path, names: &[&str]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::create_dir_all(outside).unwrap();
    for n in names {
        let target = outside.join(n);
        std::fs::write(&target, KEPT).unwrap();
        symlink(&target, dir.join(n)).unwrap();
    }
}

/// Every file of `outside` still holds [`KEPT`].
fn untouched(outside: &Path, what: &str) {
    for e in std::fs::read_dir(outside).unwrap() {
        let p = e.unwrap().path();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            KEPT,
            "{what} wrote through the link to {}",
            p.display()
        );
    }
}

#[test]
fn no_output_is_written_through_a_link_out_of_its_folder() {
    let dir = scratch("security_files_out");
    // The names `ispace sim --out` writes (a first run lists them).
    let first = dir.join("first");
    let out = run(
        "ispace",
        &["sim", "--path", "turn90", "--out", first.to_str().unwrap()],
    );
    assert!(out.status.success(), "{out:?}");
    let names: Vec<String> = std::fs::read_dir(&first)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.len() >= 4, "{names:?}");
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let (sim, outside) = (dir.join("sim"), dir.join("outside_sim"));
    links(&sim, &outside, &names);
    let out = run(
        "ispace",
        &["sim", "--path", "turn90", "--out", sim.to_str().unwrap()],
    );
    assert!(
        !out.status.success(),
        "ispace sim wrote into links: {out:?}"
    );
    untouched(&outside, "ispace sim --out");

    // The plant's and the controller's files: a plant that gets no answer (its
    // controller's address answers nothing) writes them when its time is up.
    // A plant that gets no answer (its controller's address answers nothing) writes them
    // when its time is up: first into plain files (they appear), then into links.
    let plant_names = ["summary.json", "trajectory.csv", "plant.mcap"];
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = silent.local_addr().unwrap().to_string();
    let run_plant = |files: &Path| {
        let f = |n: &str| files.join(n).display().to_string();
        let (s, c, m) = (f("summary.json"), f("trajectory.csv"), f("plant.mcap"));
        run(
            "plant",
            &[
                "--controller",
                &to,
                "--bind",
                "127.0.0.1:0",
                "--path",
                "turn90",
                "--max-time",
                "0.5",
                "--summary-json",
                &s,
                "--csv",
                &c,
                "--mcap",
                &m,
            ],
        )
    };
    let plain = dir.join("plant_plain");
    std::fs::create_dir_all(&plain).unwrap();
    run_plant(&plain);
    for n in plant_names {
        assert!(plain.join(n).is_file(), "the plant wrote no {n}");
    }
    let (files, outside) = (dir.join("plant"), dir.join("outside_plant"));
    links(&files, &outside, &plant_names);
    let out = run_plant(&files);
    assert!(!out.status.success(), "the plant wrote into links: {out:?}");
    untouched(&outside, "plant");

    // The controller's report, written as it ends (SIGTERM): plain, then a link.
    // (Refused at start, or failing as it writes: either way nothing goes through the link.)
    let report = dir.join("controller_report");
    let outside = dir.join("outside_controller");
    links(&report, &outside, &["controller.json"]);
    let plain = report.join("plain.json");
    let (mut ctl, _) = controller("127.0.0.1:0", &["--report-json", plain.to_str().unwrap()]);
    ctl.terminate();
    assert!(plain.is_file(), "the controller wrote no report");
    let r = report.join("controller.json").display().to_string();
    let mut ctl = Proc::start(
        "controller",
        &["--listen", "127.0.0.1:0", "--report-json", &r],
    );
    let mut first = String::new();
    let stdout = ctl.0.stdout.as_mut().expect("piped stdout");
    let _ = std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut first);
    let status = ctl.terminate();
    println!("controller --report-json LINK: {status}, first line {first:?}");
    untouched(&outside, "controller --report-json");
}

#[test]
fn an_input_files_content_appears_in_no_message() {
    let dir = scratch("security_files_in");
    // A file of some other kind (as /etc/shadow would be): every line holds the secret.
    let file = dir.join("not-an-input.txt");
    std::fs::write(
        &file,
        format!("root:{SECRET}hash:19000:0\n{SECRET} = \"x\"\n[{SECRET}]\n1,2,{SECRET}\n"),
    )
    .unwrap();
    let f = file.display().to_string();
    let (trace, hist, ping) = (
        format!("trace:{f}"),
        format!("hist:{f}"),
        format!("ping:{f}"),
    );
    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("ispace", vec!["sim", "--path", &f]),
        ("ispace", vec!["sim", "--robot", &f]),
        ("ispace", vec!["sim", "--scenario", &f]),
        ("ispace", vec!["sim", "--rtt", &trace]),
        ("ispace", vec!["sim", "--rtt", &hist]),
        ("ispace", vec!["sim", "--rtt", &ping]),
        ("plant", vec!["--robot", &f, "--controller", "127.0.0.1:9"]),
        ("plant", vec!["--path", &f, "--controller", "127.0.0.1:9"]),
        ("controller", vec!["--path", &f]),
        (
            "netem-proxy",
            vec![
                "--listen",
                "127.0.0.1:0",
                "--upstream",
                "127.0.0.1:9",
                "--rtt",
                &trace,
            ],
        ),
    ];
    for (program, args) in cases {
        let out = run(program, &args);
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        println!("{program} {args:?}: {}", text.trim());
        assert_eq!(out.status.code(), Some(2), "{program} {args:?}: {text}");
        assert!(
            !text.contains(SECRET),
            "{program} {args:?} printed the file's content: {text}"
        );
        // A ping log is judged as a whole: no line of it is one (no line to name).
        if !args.contains(&ping.as_str()) {
            assert!(
                text.contains("line "),
                "{program} {args:?}: no line number: {text}"
            );
        }
    }
}
