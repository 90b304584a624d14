//! `ispace conformance`: checks a third-party plant or controller against
//! `docs/PROTOCOL.md`, as Autobahn|Testsuite does for WebSocket and h2spec for HTTP/2.
//!
//! * `ispace conformance controller HOST:PORT`: the tester plays a plant ([`controller`]).
//! * `ispace conformance plant --listen HOST:PORT`: the tester plays a controller; the
//!   plant under test is pointed at it ([`plant`]).
//!
//! Each case ([`case`]) cites the section of `docs/PROTOCOL.md` it checks and prints one
//! line (pass, FAIL or n/a, with what was seen), then a total; `--json` prints the same as
//! one JSON object. The exit code is 0 only when every applicable case passed. The
//! datagrams are built by [`craft`] and go through one socket ([`link`]).

mod case;
mod controller;
mod controller_amplification;
mod controller_cases;
mod controller_cookie;
mod controller_reference;
mod controller_sequence;
mod craft;
mod expect;
mod link;
mod plant;
mod plant_cases;
mod plant_goal;
mod plant_reference;
mod plant_sequence;

use anyhow::Context;
use clap::{Args, Subcommand};
use common::plant_core::LoopMode;
use common::scenario::MiddlewareKind;
use shell::cli::ScenarioArgs;
use shell::exit::config_err;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum ConformanceCmd {
    /// Play a plant against the controller at HOST:PORT.
    Controller(ControllerArgs),
    /// Play a controller on --listen HOST:PORT; start the plant under test against it.
    Plant(PlantArgs),
}

/// What both testers take: the report's form and the configuration the peer shares
/// (docs/PROTOCOL.md §15), and nothing else.
#[derive(Args, Debug)]
pub struct Common {
    /// Print the report as JSON: {"cases": [{"id", "section", "result", "detail",
    /// "expected"}], "passed", "failed"}.
    #[arg(long)]
    pub json: bool,
    /// Scenario file the peer runs with: its path, goal radius, key file and middleware
    /// are used; the flags below override them.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// The key file the peer uses (docs/PROTOCOL.md §9); without it the keyed cases are n/a.
    #[arg(long, value_name = "FILE")]
    pub key_file: Option<String>,
    /// The path the peer follows (builtin name or path file), for the FLAG_DONE cases
    /// [default: ispace].
    #[arg(long)]
    pub path: Option<String>,
    /// The arrival radius at the end of the path (m), for the FLAG_DONE cases
    /// [default: 0.05].
    #[arg(long, allow_hyphen_values = true)]
    pub goal_radius: Option<f64>,
    /// The middleware the peer runs: `stream` makes the reference packet's cases apply
    /// [default: gsm].
    #[arg(long, value_parser = |s: &str| s.parse::<MiddlewareKind>().map_err(|e| e.to_string()))]
    pub middleware: Option<MiddlewareKind>,
    /// The loop the peer runs (docs/PROTOCOL.md §11.5): the plant tester checks a periodic
    /// plant's samples and commands by the periodic loop's rules [default: periodic].
    #[arg(long = "loop", value_parser = |s: &str| s.parse::<LoopMode>())]
    pub loop_mode: Option<LoopMode>,
    /// The plant's sampling period (s), for the periodic loop's sampling case
    /// [default: 0.01].
    #[arg(long)]
    pub period: Option<f64>,
}

impl Common {
    /// The scenario these flags (and the file) define, as every binary reads it.
    fn scenario(&self) -> ScenarioArgs {
        let mut a = ScenarioArgs {
            scenario: self.scenario.clone(),
            ..ScenarioArgs::default()
        };
        a.run.key_file = self.key_file.clone();
        a.run.path = self.path.clone();
        a.run.goal_radius = self.goal_radius;
        a.controller.middleware = self.middleware;
        a.plant.loop_mode = self.loop_mode;
        a.plant.period = self.period;
        a
    }
}

#[derive(Args, Debug)]
pub struct ControllerArgs {
    /// The controller under test, HOST:PORT (loopback or a network you own).
    pub target: String,
    #[command(flatten)]
    pub common: Common,
}

#[derive(Args, Debug)]
pub struct PlantArgs {
    /// Where to listen for the plant under test, HOST:PORT.
    #[arg(long)]
    pub listen: String,
    /// End by driving the robot through the goal without FLAG_DONE: checks the plant's own
    /// goal check (docs/PROTOCOL.md §14) instead of its stop on FLAG_DONE (`done.stop`).
    #[arg(long)]
    pub to_goal: bool,
    #[command(flatten)]
    pub common: Common,
}

fn addr(flag: &str, s: &str) -> anyhow::Result<SocketAddr> {
    s.to_socket_addrs()
        .map_err(|e| config_err(format!("{flag} {s}"), e))?
        .next()
        .ok_or_else(|| config_err(format!("{flag} {s}"), "resolves to no address"))
}

pub fn main(cmd: ConformanceCmd) -> anyhow::Result<()> {
    let (report, json) = match cmd {
        ConformanceCmd::Controller(a) => {
            let resolved = a.common.scenario().resolve_endpoint()?;
            let target = addr("HOST:PORT", &a.target)?;
            let bind: SocketAddr = if target.is_ipv4() {
                "0.0.0.0:0"
            } else {
                "[::]:0"
            }
            .parse()
            .context("bind address")?;
            let socket = UdpSocket::bind(bind).context("binding the tester's socket")?;
            let link = link::Link::new(socket, Some(target), resolved.key.clone());
            let goal = resolved.scenario.goal_radius;
            let middleware = resolved.scenario.controller.middleware;
            (
                controller::run(link, &resolved.path, goal, middleware),
                a.common.json,
            )
        }
        ConformanceCmd::Plant(a) => {
            let resolved = a.common.scenario().resolve_endpoint()?;
            let listen = addr("--listen", &a.listen)?;
            let socket =
                UdpSocket::bind(listen).map_err(|e| config_err(format!("--listen {listen}"), e))?;
            // The test harness (and a user's script) waits for this line to start the plant.
            eprintln!("listening on {}", socket.local_addr()?);
            let link = link::Link::new(socket, None, resolved.key.clone());
            let middleware = resolved.scenario.controller.middleware;
            let plant = &resolved.scenario.plant;
            let periodic = (plant.loop_mode == LoopMode::Periodic).then_some(plant.period);
            let goal = a
                .to_goal
                .then_some((&*resolved.path, resolved.scenario.goal_radius));
            (plant::run(link, middleware, periodic, goal), a.common.json)
        }
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.text());
    }
    if report.failed > 0 {
        anyhow::bail!(
            "{} of {} applicable cases failed",
            report.failed,
            report.passed + report.failed
        );
    }
    Ok(())
}
