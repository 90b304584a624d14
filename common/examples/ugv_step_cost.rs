//! Cost of simulated time of the UGV model (docs/UGV.md, "Cost"): nanoseconds of CPU per
//! simulated second, stepped like the plant (1 ms calls, a new command every 0.25 s) and in
//! one long call; best of 5 rounds, as the machine may be shared.
//!
//! `cargo run --release -p common --example ugv_step_cost`

use common::ugv::{Ugv, UgvParams};
use proto::geom::{Command, Pose};
use std::time::Instant;

fn main() {
    let mut u = Ugv::new(UgvParams::ana2(), Pose::new(0.0, 0.0, 0.0));
    u.set_command(Command::new(0.3, 0.0));
    let (mut best_small, mut best_big) = (f64::INFINITY, f64::INFINITY);
    for round in 0..5 {
        // 20 s runs with a new command every 0.25 s, stepped at 1 ms (plant-like)
        let runs = 10;
        let start = Instant::now();
        for run in 0..runs {
            for k in 0..20_000 {
                if k % 250 == 0 {
                    let t = ((round * runs + run) * 20_000 + k) as f64 * 1e-3;
                    u.set_command(Command::new(0.3 + 0.1 * t.sin(), 1.5 * (0.7 * t).cos()));
                }
                u.step(1e-3);
            }
        }
        let per_s = start.elapsed().as_nanos() as f64 / (runs as f64 * 20.0);
        best_small = best_small.min(per_s);
        let start = Instant::now();
        for _ in 0..runs {
            u.step(20.0);
        }
        let per_s = start.elapsed().as_nanos() as f64 / (runs as f64 * 20.0);
        best_big = best_big.min(per_s);
    }
    assert!(u.pose().is_finite(), "the model left the finite states");
    println!("ns per simulated second: {best_small:.0} (1 ms calls, command every 0.25 s)");
    println!("ns per simulated second: {best_big:.0} (one 20 s call)");
    println!(
        "a 20 s run at 1 ms calls: {:.3} ms",
        best_small * 20.0 / 1e6
    );
}
