//! Loss and duplication over real UDP with the three real binaries: the loop
//! completes the path under 5 % random loss and under bursty (Gilbert-Elliott) loss, the
//! plant's RTTs never include a resend's wait, and duplicated commands are never applied
//! twice.

use ispace_integration::scratch;
use serde_json::Value;
use std::path::Path;

/// `ispace run` in the stop-and-wait loop, whose resends these tests check (the default
/// loop is the periodic one, which has none).
fn ispace_run(dir: &Path, args: &[&str]) -> Value {
    let mut all = vec!["--loop", "stop-and-wait"];
    all.extend_from_slice(args);
    ispace_integration::ispace_run(dir, &all)
}

fn u(v: &Value, k: &str) -> u64 {
    v[k].as_u64()
        .unwrap_or_else(|| panic!("{k} missing in {v}"))
}

#[test]
fn five_percent_random_loss_completes_the_builtin_path() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_loss_5pct");
    let s = ispace_run(&dir, &["--loss", "0.05", "--seed", "3"]);
    assert_eq!(s["reached_goal"], true, "{s}");
    let (up, down) = (&s["proxy"]["up"], &s["proxy"]["down"]);
    let lost = u(&up["dropped"], "loss") + u(&down["dropped"], "loss");
    // About 5 % of some 2 x 110 datagrams.
    assert!(lost >= 3, "only {lost} lost: {up} {down}");
    // Every loss is recovered by a resend (one per lost sample or reply), except a loss in
    // the last round trip, when the robot may arrive before the resend timeout.
    assert!(u(&s, "resends") + 1 >= lost, "{s}");
    println!(
        "5 % loss: lost {lost}, resends {}, J {:.3}",
        u(&s, "resends"),
        s["j"]
    );
}

#[test]
fn bursty_loss_completes_the_path() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_loss_gilbert");
    // Good -> bad 3 %, bad -> good 30 %: ~9 % loss in bursts of ~3.3 datagrams.
    let s = ispace_run(&dir, &["--gilbert", "0.03,0.3", "--seed", "5"]);
    assert_eq!(s["reached_goal"], true, "{s}");
    let up = &s["proxy"]["up"]["dropped"];
    let down = &s["proxy"]["down"]["dropped"];
    let lost = u(up, "burst_loss") + u(down, "burst_loss");
    assert!(lost >= 5, "{up} {down}");
    println!(
        "bursty loss: lost {lost}, resends {}, J {:.3}",
        u(&s, "resends"),
        s["j"]
    );
}

#[test]
fn rtts_measured_under_loss_never_include_a_resend_wait() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_loss_rtt");
    // Constant 0.2 s RTT and 20 % loss: the resend timeout is >= 1.25 x 0.2 s, so an RTT
    // measured from the first send of a resent sample would be >= 0.45 s.
    let s = ispace_run(
        &dir,
        &[
            "--rtt",
            "const:0.2",
            "--loss",
            "0.2",
            "--path",
            "turn90",
            "--seed",
            "2",
        ],
    );
    assert_eq!(s["reached_goal"], true, "{s}");
    assert!(u(&s, "resends") >= 5, "{s}");
    let min = s["rtt_min_s"].as_f64().unwrap();
    let max = s["rtt_max_s"].as_f64().unwrap();
    let p50 = s["rtt_p50_s"].as_f64().unwrap();
    assert!(min >= 0.2 && (p50 - 0.2).abs() < 0.01, "{s}");
    // Had the plant timed a resent sample from its first send, each answered run of resends
    // would leave an RTT of at least 0.45 s: about 0.64 per resend (a resend is answered
    // with probability 0.8^2). A host stall of this loaded VM can stretch one real round
    // trip that far too (0.92 s was seen once), so count: long RTTs must be fewer than half
    // the resends (docs/RELIABILITY.md). In virtual time, without stalls, every RTT is the
    // 0.2 s (`ispace`: under_loss_every_rtt_is_one_round_trip_of_the_answered_sample).
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut rtts: Vec<f64> = csv
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(8)?.parse::<f64>().ok())
        .filter(|r| r.is_finite())
        .collect();
    rtts.dedup();
    let long = rtts.iter().filter(|&&r| r >= 0.4).count() as u64;
    let resends = u(&s, "resends");
    assert!(
        2 * long < resends,
        "{long} RTTs of 0.4 s or more against {resends} resends (max {max} s): \
         resend waits were measured as RTTs"
    );
    println!(
        "rtt under 20 % loss: min {min:.4} p50 {p50:.4} max {max:.4} s; \
         {long} of {} RTTs >= 0.4 s, {resends} resends",
        rtts.len()
    );
}

#[test]
fn duplicated_commands_are_never_applied_twice() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("reliability_duplicate");
    // Every datagram in both directions delivered twice.
    let s = ispace_run(
        &dir,
        &[
            "--rtt",
            "const:0.05",
            "--duplicate",
            "1",
            "--path",
            "turn90",
        ],
    );
    assert_eq!(s["reached_goal"], true, "{s}");
    let ctrl = &s["controller"]["counters"];
    let down = &s["proxy"]["down"];
    let applied = u(&s, "commands_applied");
    let replies = u(ctrl, "replies");
    // The controller answers each sample once (the duplicate sample is stale); the last
    // sample may still be in the proxy when the run ends.
    let samples = u(&s, "samples");
    let ctrl_stale = u(&ctrl["drops"], "stale");
    assert!(ctrl_stale <= samples && ctrl_stale + 1 >= samples, "{ctrl}");
    assert!(replies <= samples && replies + 1 >= samples, "{ctrl}");
    // ... and the plant applies each answer at most once: every second copy is dropped.
    assert!(u(down, "duplicated") >= applied, "{down}");
    assert!(applied <= replies);
    let second_copies = u(&s["drops"], "stale") + s["drops"]["after_finish"].as_u64().unwrap_or(0);
    assert!(second_copies + 1 >= applied, "{s}");
    println!(
        "duplication: samples {}, replies {replies}, applied {applied}, plant stale drops {}",
        u(&s, "samples"),
        u(&s["drops"], "stale")
    );
}
