//! `ispace`: run the whole iSpace loop on loopback with one command.
//!
//! `ispace run` starts `controller`, `netem-proxy` (unless `--rtt none` and no extra delay)
//! and `plant` as OS processes on free loopback ports, shows the robot's progress, stops
//! them cleanly when the robot arrives, and prints and writes the result: J1, J2, J, RTT
//! statistics, packet counts, and an SVG plot of the trajectory against the path.

mod bundle;
mod conformance;
mod fuzz;
mod lab;
mod out;
mod plot;
mod progress;
mod record;
mod recover;
mod report;
mod robot;
mod run;
mod siblings;
mod sim;
mod spawn;
mod svg;

use clap::{Parser, Subcommand};

/// The exit codes of `ispace run` and `ispace sim` (README, "Reading the result").
const EXIT_CODES: &str = "Exit codes: 0 the robot reached the goal (or the run was stopped by \
Ctrl-C), 3 the run ended without reaching it (time cap, watchdog, no command; the summary's \
\"completed\" and \"reason\" say which), 2 bad configuration, 1 any other failure.";
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(version, about = "The iSpace networked-control loop on loopback")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Run plant, netem-proxy and controller as processes and score the run.
    #[command(after_help = EXIT_CODES)]
    Run(run::RunOptions),
    /// The same run in virtual time (the same cores, a simulated network): deterministic.
    #[command(after_help = EXIT_CODES)]
    Sim(run::RunOptions),
    /// Print the scenario the flags (and `--scenario FILE`) define, as a scenario file
    /// (`--bundle DIR`: write it as a portable folder, its files beside it).
    Scenario(bundle::ScenarioCmd),
    /// Join the recordings of a run started by hand (plant.mcap, controller.mcap and the
    /// proxy's --record file) into one, as `ispace run` does.
    Merge(record::MergeArgs),
    /// A simulated robot for other stacks: `--ros2` serves the Ana2 as a ROS 2 robot
    /// (Odometry and TF out, cmd_vel in; docs/ROS2.md).
    Robot(robot::RobotOptions),
    /// Experiments reproducing the dissertation's studies (virtual time, all cores).
    #[command(subcommand)]
    Lab(lab::LabCmd),
    /// Check a third-party plant or controller against docs/PROTOCOL.md.
    #[command(subcommand)]
    Conformance(conformance::ConformanceCmd),
    /// Fuzz a running plant or controller: valid sessions with mutated datagrams between
    /// their packets; checks it stays up, flat in memory and accounts for every datagram.
    #[command(subcommand)]
    Fuzz(fuzz::FuzzCmd),
    /// Rewrite a recording cut short (its process killed) with its summary and index.
    Recover(recover::RecoverOptions),
}

fn main() -> ExitCode {
    shell::init_tracing();
    let cli = match shell::exit::parse_cli::<Cli>("ispace") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let result = match cli.cmd {
        // Only `run` starts the sibling binaries; `sim` and `lab` run in-process.
        Cmd::Run(args) => siblings::ensure_built().and_then(|()| run::main(args)),
        Cmd::Sim(args) => sim::main(args),
        Cmd::Scenario(cmd) => bundle::main(cmd),
        Cmd::Merge(a) => record::merge_main(a),
        Cmd::Lab(cmd) => lab::main(cmd),
        Cmd::Conformance(cmd) => conformance::main(cmd),
        Cmd::Fuzz(cmd) => fuzz::main(cmd),
        Cmd::Robot(o) => robot::main(o),
        Cmd::Recover(o) => recover::main(o),
    };
    shell::exit::report("ispace", result)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_consistent() {
        // No two flags clash in any subcommand (the scenario's flags are flattened into
        // most of them): checked in release too, and by clap in debug builds.
        shell::cli::assert_no_flag_clashes::<super::Cli>();
        <super::Cli as clap::CommandFactory>::command().debug_assert();
    }
}
