//! `bench`: the timing, speed and scale benchmarks (`docs/PERFORMANCE.md`), each beside a
//! baseline measured in the same run, printed as one table. All on loopback, with the real
//! binaries (`netem-proxy`, `controller`, `plant`) as OS processes where a figure is about
//! them.
//!
//! `cargo run --release -p bench -- all` runs everything (a few minutes); each target has
//! its own subcommand; `smoke` runs every benchmark at tiny sizes (checks the code, not the
//! figures). See `docs/PERFORMANCE.md`.

mod attack;
mod attack_unkeyed;
mod decision;
mod fidelity;
mod fleet;
mod floor;
mod fuzz;
mod gaps;
mod law;
mod loadgen;
mod plant_rt;
mod proxy_record;
mod recording;
mod release;
mod ros2;
mod rtt_cost;
mod sim;
mod throughput;
mod util;

use clap::{Parser, Subcommand};
use util::Row;

/// Sampling period of the fidelity fleet: the plant's default `T`. (Until 2026-12-13 the
/// bench ran the fleet at T = 1 ms: 40,000 ticks/s sharing the 2 cores with the loop, and
/// a higher added latency, docs/PERFORMANCE.md.)
const FIDELITY_PERIOD: f64 = 0.01;

#[derive(Parser)]
#[command(about = "iSpace runtime benchmarks: timing, speed and scale (docs/PERFORMANCE.md)")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Every benchmark, full size.
    All {
        /// Skip the SciPy comparison.
        #[arg(long)]
        no_python: bool,
    },
    /// Every benchmark at tiny sizes (CI smoke test: no figure is judged).
    Smoke,
    /// Platform floor: gaps in a pure spin loop.
    Floor {
        #[arg(long, default_value_t = 3.0)]
        secs: f64,
    },
    /// The raw ping-pong against the gap between round trips (sleeping and spinning).
    Gaps {
        /// Seconds of gaps per point (3-200 round trips each).
        #[arg(long, default_value_t = 3.0)]
        budget: f64,
    },
    /// 1. Proxy release accuracy.
    Release {
        #[arg(long, default_value_t = 10_000)]
        n: usize,
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
    },
    /// 2. Fidelity (KS, runtime-added latency) through the proxy.
    Fidelity {
        #[arg(long, default_value_t = 40)]
        plants: usize,
        #[arg(long, default_value_t = 14.0)]
        secs: f64,
        /// Sampling period of the fleet's plants (s; the plant's own default, 10 ms).
        #[arg(long, default_value_t = FIDELITY_PERIOD)]
        period: f64,
    },
    /// 3. Plant real time (jitter, command-to-effect, CPU).
    PlantRt {
        #[arg(long, default_value_t = 5.0)]
        secs: f64,
    },
    /// 4. Simulation speed (and SciPy).
    Sim {
        #[arg(long, default_value_t = 20)]
        repeats: usize,
        #[arg(long)]
        no_python: bool,
    },
    /// 5. Fleet scale.
    Fleet {
        #[arg(long, value_delimiter = ',', default_values_t = vec![250, 500, 1000, 1500])]
        sizes: Vec<usize>,
        #[arg(long, default_value_t = 5.0)]
        secs: f64,
    },
    /// 5b. The controller under a synthetic fleet (bench load tool, no physics).
    Loadgen {
        #[arg(long, value_delimiter = ',', default_values_t = vec![1000, 2000, 4000])]
        sizes: Vec<usize>,
        #[arg(long, default_value_t = 4.0)]
        secs: f64,
    },
    /// 7. What the ROS 2 bridge adds (in a network namespace; root).
    Ros2 {
        #[arg(long, default_value_t = 8.0)]
        secs: f64,
    },
    /// The keyed controller under a captured sample replayed from many addresses, then the
    /// unkeyed attacks at full size: 150 samples/s of RTT 3,600 s, 10,000 plant ids, 1,024
    /// proxy flows, 33,000 datagrams/s through the proxy.
    Attack {
        /// Source addresses of the replay (127.1.x.y).
        #[arg(long, default_value_t = 10_000)]
        addresses: u32,
    },
    /// `ispace fuzz` against the controller and the plant, `datagrams` mutants each.
    Fuzz {
        #[arg(long, default_value_t = 1_000_000)]
        datagrams: u64,
    },
    /// The controller core's cost per sample reporting an RTT of 3,600 s, against 50 ms.
    RttCost {
        /// Samples per run.
        #[arg(long, default_value_t = 3000)]
        samples: u64,
    },
    /// One decision of the controller core per compensator, in-process.
    Decision {
        /// Sessions served round robin.
        #[arg(long, default_value_t = 1000)]
        sessions: usize,
        /// Samples per session.
        #[arg(long, default_value_t = 20)]
        rounds: u64,
        /// Interleaved runs (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// The proxy's delay law at scale: KS per direction, release error, loss.
    Law {
        /// Datagrams through the proxy, half each way.
        #[arg(long, default_value_t = 1_000_000)]
        datagrams: usize,
        /// Datagrams per second through the proxy, both ways together.
        #[arg(long, default_value_t = 100_000.0)]
        rate: f64,
    },
    /// 6. Proxy throughput.
    Throughput {
        #[arg(long, default_value_t = 3.0)]
        secs: f64,
        /// Offered datagrams per second (0: as fast as the sender can).
        #[arg(long, default_value_t = 300_000.0)]
        rate: f64,
    },
    /// Recordings (figure 7): a fleet recorded by the controller, MCAP write throughput.
    Recording {
        #[arg(long, default_value_t = 1000)]
        plants: usize,
        #[arg(long, default_value_t = 5.0)]
        secs: f64,
        /// Sampling period of the fleet's plants (s).
        #[arg(long, default_value_t = 0.1)]
        period: f64,
        /// Messages of the write-throughput figure.
        #[arg(long, default_value_t = 1_000_000)]
        messages: usize,
    },
    #[command(hide = true, name = "__receiver")]
    Receiver {
        #[arg(long)]
        count: usize,
    },
    #[command(hide = true, name = "__law-echo")]
    LawEcho {
        #[arg(long)]
        count: usize,
    },
    #[command(hide = true, name = "__echo")]
    Echo {
        /// Poll the socket without sleeping.
        #[arg(long)]
        spin: bool,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match real_main(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn section(name: &str, r: anyhow::Result<Vec<Row>>, rows: &mut Vec<Row>) {
    eprintln!("bench: {name} done");
    match r {
        Ok(mut v) => rows.append(&mut v),
        Err(e) => {
            rows.push(Row::new(name, "-", format!("error: {e:#}"), String::new()).pass(false))
        }
    }
}

fn real_main(cli: Cli) -> anyhow::Result<()> {
    let rows = match cli.cmd {
        Cmd::Receiver { count } => return release::receiver(count),
        Cmd::Echo { spin } => return gaps::echo(spin),
        Cmd::LawEcho { count } => return law::echo(count),
        Cmd::All { no_python } => all(no_python)?,
        Cmd::Smoke => smoke()?,
        cmd => one(cmd)?,
    };
    util::print_table(&rows);
    Ok(())
}

/// `bench all`: every benchmark at full size, a failed one as an error row.
fn all(no_python: bool) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    util::ensure_built()?;
    let t = std::time::Instant::now();
    rows.extend(floor::run(3.0));
    section("release", release::run(10_000, 1000.0), &mut rows);
    section(
        "fidelity",
        fidelity::run(40, 14.0, FIDELITY_PERIOD),
        &mut rows,
    );
    section("gaps", gaps::run(3.0), &mut rows);
    section("plant-rt", plant_rt::run(5.0), &mut rows);
    section("sim", sim::run(20, !no_python), &mut rows);
    section("fleet", fleet::run(&[250, 500, 1000, 1500], 5.0), &mut rows);
    section("loadgen", loadgen::run(&[1000, 2000, 4000], 4.0), &mut rows);
    section("throughput", throughput::run(3.0, 300_000.0), &mut rows);
    section("law", law::run(1_000_000, 100_000.0), &mut rows);
    section("rtt-cost", rtt_cost::run(3000), &mut rows);
    section("decision", decision::run(1000, 20, 3), &mut rows);
    section("attack", attack::run(10_000), &mut rows);
    section(
        "attack, unkeyed",
        attack_unkeyed::run(10_000, 1024, 33),
        &mut rows,
    );
    section("fuzz", fuzz::run(1_000_000), &mut rows);
    section("ros2", ros2::run(8.0), &mut rows);
    section(
        "recording",
        recording::run(1000, 5.0, 0.1, 1_000_000),
        &mut rows,
    );
    rows.extend(floor::run(3.0));
    eprintln!("bench: all in {:.0} s", t.elapsed().as_secs_f64());
    Ok(rows)
}

/// `bench smoke`: every benchmark at tiny sizes; the first error stops it.
fn smoke() -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    util::ensure_built()?;
    rows.extend(floor::run(0.1));
    rows.extend(release::run(50, 500.0)?);
    rows.extend(fidelity::run(2, 1.0, 0.001)?);
    rows.extend(gaps::run(0.01)?);
    rows.extend(plant_rt::run(0.3)?);
    rows.extend(sim::run(1, false)?);
    rows.extend(fleet::run(&[3], 0.5)?);
    rows.extend(loadgen::run(&[3], 0.3)?);
    rows.extend(throughput::run(0.2, 300_000.0)?);
    rows.extend(law::run(2000, 20_000.0)?);
    rows.extend(rtt_cost::run(20)?);
    rows.extend(decision::run(3, 3, 1)?);
    rows.extend(attack::run(50)?);
    rows.extend(fuzz::run(2_000)?);
    rows.extend(ros2::run(1.0)?);
    rows.extend(recording::run(3, 0.5, 0.1, 1000)?);
    Ok(rows)
}

/// One benchmark's subcommand; those that run the real binaries build them first.
fn one(cmd: Cmd) -> anyhow::Result<Vec<Row>> {
    let in_process = matches!(
        cmd,
        Cmd::Floor { .. }
            | Cmd::Gaps { .. }
            | Cmd::Sim { .. }
            | Cmd::RttCost { .. }
            | Cmd::Decision { .. }
    );
    if !in_process {
        util::ensure_built()?;
    }
    Ok(match cmd {
        Cmd::Floor { secs } => floor::run(secs),
        Cmd::Gaps { budget } => gaps::run(budget)?,
        Cmd::Release { n, rate } => release::run(n, rate)?,
        Cmd::Fidelity {
            plants,
            secs,
            period,
        } => fidelity::run(plants, secs, period)?,
        Cmd::PlantRt { secs } => plant_rt::run(secs)?,
        Cmd::Sim { repeats, no_python } => sim::run(repeats, !no_python)?,
        Cmd::Fleet { sizes, secs } => fleet::run(&sizes, secs)?,
        Cmd::Loadgen { sizes, secs } => loadgen::run(&sizes, secs)?,
        Cmd::Ros2 { secs } => ros2::run(secs)?,
        Cmd::RttCost { samples } => rtt_cost::run(samples)?,
        Cmd::Decision {
            sessions,
            rounds,
            repeats,
        } => decision::run(sessions, rounds, repeats)?,
        Cmd::Attack { addresses } => {
            let mut rows = attack::run(addresses)?;
            // The unkeyed attacks at full size (docs/RELIABILITY.md, "Under attack").
            rows.extend(attack_unkeyed::run(10_000, 1024, 33)?);
            rows
        }
        Cmd::Law { datagrams, rate } => law::run(datagrams, rate)?,
        Cmd::Fuzz { datagrams } => fuzz::run(datagrams)?,
        Cmd::Throughput { secs, rate } => throughput::run(secs, rate)?,
        Cmd::Recording {
            plants,
            secs,
            period,
            messages,
        } => recording::run(plants, secs, period, messages)?,
        Cmd::Receiver { .. }
        | Cmd::LawEcho { .. }
        | Cmd::Echo { .. }
        | Cmd::All { .. }
        | Cmd::Smoke => {
            unreachable!("dispatched by real_main")
        }
    })
}

#[cfg(test)]
#[test]
fn no_two_flags_clash() {
    shell::cli::assert_no_flag_clashes::<Cli>();
}
