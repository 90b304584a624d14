//! The platform floor: a pure spin loop reading the monotonic clock; every gap between two
//! consecutive reads is time the thread did not run (host vCPU stalls, preemption).

use crate::util::{quantile, us, Row};
use std::time::{Duration, Instant};

pub fn run(secs: f64) -> Vec<Row> {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    let mut last = Instant::now();
    let mut gaps = Vec::new();
    let mut reads = 0u64;
    while last < end {
        let now = Instant::now();
        let g = (now - last).as_secs_f64();
        if g > 20e-6 {
            gaps.push(g);
        }
        reads += 1;
        last = now;
    }
    let over_1ms = gaps.iter().filter(|&&g| g > 1e-3).count();
    // Gaps a loop of ~50 us meets: at this rate per core, a loop crossing both cores has
    // about 2 x rate x (50 us + the gap) chance of one (the tail of figures 1-3).
    let over_100us = gaps.iter().filter(|&&g| g > 100e-6).count();
    let max = gaps.iter().cloned().fold(0.0, f64::max);
    let lost: f64 = gaps.iter().sum();
    vec![Row::new(
        "platform floor: spin-loop gaps > 20 us",
        "-",
        format!(
            "largest {}, {:.1}/s over 100 us, {:.1}/s over 1 ms, p99 of gaps {}, {:.2} % of \
             time lost",
            us(max),
            over_100us as f64 / secs,
            over_1ms as f64 / secs,
            us(quantile(&gaps, 0.99)),
            100.0 * lost / secs
        ),
        format!("{reads} clock reads in {secs} s"),
    )]
}
