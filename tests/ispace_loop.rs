//! The whole loop over real UDP on loopback: `ispace run` starts the three real binaries as
//! OS processes. Bounds come from measured runs (docs/RESULTS.md) plus a margin.

use ispace_integration::{ispace_run, mean_std, scratch};

#[test]
fn no_delay_run_completes_the_builtin_path() {
    let _rt = ispace_integration::realtime();
    let dir = scratch("no_delay");
    let s = ispace_run(&dir, &["--rtt", "none", "--middleware", "none"]);
    assert_eq!(s["reached_goal"], true, "{s}");
    let j1 = s["j1"].as_f64().unwrap();
    let j2 = s["j2"].as_f64().unwrap();
    let j = s["j"].as_f64().unwrap();
    // No delay means RTT is loopback only: well under a millisecond. The median moves only
    // if most round trips are late, which this VM's host stalls (1-30 ms several times a
    // second, 27-55 ms now and then, docs/RESULTS.md) do not do; they do move the mean, a
    // benchmark figure (`bench`), printed here, not judged.
    let (p50, mean) = (
        s["rtt_p50_s"].as_f64().unwrap(),
        s["rtt_mean_s"].as_f64().unwrap(),
    );
    println!(
        "no delay: RTT p50 {:.0} us, mean {:.0} us",
        p50 * 1e6,
        mean * 1e6
    );
    assert!(p50 < 0.002, "RTT median {p50} s with no delay: {s}");
    // Regression pins, not derived figures: bounds set with margin above a run's J1 0.033
    // and J2 18.35 s (J 0.97). A change of the plant model, the tracker or the path moves
    // them; update them from a new run.
    assert!(j1 < 0.06, "J1 {j1}");
    assert!(j2 < 21.0, "J2 {j2}");
    assert!(
        (j - 1.0).abs() < 0.15,
        "J {j} should be about 1 (weights normalise this run)"
    );
    assert!(dir.join("trajectory.svg").exists());
    assert!(dir.join("trajectory.csv").exists());
}

/// iSpace delay with and without GSM: the GSM run scores a lower J, and the delays the proxy
/// applied follow the builtin histogram. Both runs share one test so they do not compete
/// for the two cores with each other's timing.
#[test]
fn gsm_beats_no_middleware_under_ispace_delay() {
    let _rt = ispace_integration::realtime();
    let dir_none = scratch("ispace_none");
    let none = ispace_run(
        &dir_none,
        &[
            "--rtt",
            "builtin:ispace",
            "--middleware",
            "none",
            "--seed",
            "1",
        ],
    );
    let dir_gsm = scratch("ispace_gsm");
    let gsm = ispace_run(
        &dir_gsm,
        &[
            "--rtt",
            "builtin:ispace",
            "--middleware",
            "gsm",
            "--seed",
            "2",
        ],
    );
    for s in [&none, &gsm] {
        assert_eq!(s["reached_goal"], true, "{s}");
        let mean = s["rtt_mean_s"].as_f64().unwrap();
        // Injected mean 0.2369 s; this VM's scheduler stalls add a few ms on average. In
        // the periodic loop (the default) the plant times the samples answered, which
        // skip the slow draws the controller drops as stale: about 7 ms less (sim 0.2309).
        assert!(
            (0.222..0.275).contains(&mean),
            "plant-observed RTT mean {mean}"
        );
    }
    let j_none = none["j"].as_f64().unwrap();
    let j_gsm = gsm["j"].as_f64().unwrap();
    assert!(
        j_gsm < j_none,
        "GSM J {j_gsm} not below unprotected J {j_none}"
    );
    // The periodic loop (the default), seed 2 over real UDP here: GSM J about 0.8,
    // unprotected J 7.2 (virtual time, seed 1: 0.82 and 9.35; docs/RESULTS.md). The shape
    // of the dissertation's Chapter V results: GSM recovers most of what the delay costs.
    assert!(j_gsm < 2.0, "GSM J {j_gsm}");
    assert!(j_none > 4.0, "unprotected J {j_none}");
    assert!(
        (j_none - j_gsm) / (j_none - 1.0) > 0.6,
        "GSM recovers only part of the delay's cost: J {j_gsm} vs {j_none}"
    );

    // The delays the proxy applied over both runs (independent seeds, about 350 delays)
    // follow the histogram: mean and std within 4 standard errors, and the
    // Kolmogorov-Smirnov distance to the histogram's CDF below its 1 % critical value.
    let mut rtts: Vec<f64> = vec![];
    for dir in [&dir_none, &dir_gsm] {
        let text = std::fs::read_to_string(dir.join("proxy_delays.csv")).unwrap();
        rtts.extend(text.lines().skip(1).filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f.get(1) == Some(&"up"))
                .then(|| f.get(4)?.parse::<f64>().ok())
                .flatten()
        }));
    }
    let n = rtts.len() as f64;
    assert!(n > 200.0, "only {n} uplink delays recorded");
    let (mean, std) = mean_std(&rtts);
    let (m0, s0) = (0.2369, 0.0127);
    assert!(
        (mean - m0).abs() < 4.0 * s0 / n.sqrt(),
        "applied RTT mean {mean}, n {n}"
    );
    assert!(
        (std - s0).abs() < 4.0 * s0 / (2.0 * n).sqrt(),
        "applied RTT std {std}, n {n}"
    );
    let hist = common::rtt::Histogram::ispace();
    rtts.sort_by(f64::total_cmp);
    let ks = rtts
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let f = hist.cdf(x);
            (f - i as f64 / n).abs().max((f - (i + 1) as f64 / n).abs())
        })
        .fold(0.0, f64::max);
    assert!(ks < 1.63 / n.sqrt(), "KS distance {ks} with n {n}");
    let (min, max) = (rtts[0], rtts[rtts.len() - 1]);
    assert!(
        min >= 0.2099 && max <= 0.2811,
        "applied RTTs span [{min}, {max}]"
    );
}
