//! `ispace fuzz`: a stateful fuzzer against a running plant or controller.
//!
//! * `ispace fuzz controller HOST:PORT`: the fuzzer plays plants ([`against_controller`]).
//! * `ispace fuzz plant --listen HOST:PORT`: the fuzzer plays a controller; the plant
//!   under test is pointed at it ([`against_plant`]).
//!
//! Each starts from valid sessions (keyed with `--key-file`, in the loop of `--loop`) and
//! sends, between their packets, datagrams derived from them by seeded mutations
//! ([`mutate`]): fields, lengths, bytes, tags, order (earlier datagrams again, answers
//! reordered) and timing (pauses, a burst spread out, a sample left unanswered). It
//! checks that the peer keeps answering its valid session, that the process neither exits
//! nor grows (`--pid`: `/proc/PID/status`, [`watch`]), that every datagram is accounted for
//! in the peer's report (`--report`: each one taken or dropped with a reason, adding up to
//! what was sent), and that a valid session run after the fuzzing completes. The exit
//! code is 0 only when every check passed.

mod against_controller;
mod against_plant;
mod mutate;
mod watch;

use anyhow::Context;
use clap::{Args, Subcommand};
use mutate::Mutator;
use serde::Serialize;
use shell::cli::ScenarioArgs;
use shell::exit::config_err;
use std::collections::BTreeMap;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Subcommand, Debug)]
pub enum FuzzCmd {
    /// Play plants against the controller at HOST:PORT.
    Controller(ControllerArgs),
    /// Play a controller on --listen HOST:PORT; start the plant under test against it.
    Plant(PlantArgs),
}

/// What both fuzzers take. The scenario's `--seed` seeds every choice of the fuzzer too
/// (mutations, their order and timing).
#[derive(Args, Debug)]
pub struct Common {
    /// Datagrams to derive by mutation (besides the valid sessions' own).
    #[arg(long, default_value_t = 20_000)]
    pub datagrams: u64,
    /// Mutated datagrams sent between two packets of the valid session.
    #[arg(long, default_value_t = 48)]
    pub burst: u32,
    /// The process under test: checked to stay up, its resident memory followed.
    #[arg(long)]
    pub pid: Option<u32>,
    /// The report the process under test writes when it stops (the controller's
    /// --report-json, stopped by the fuzzer with SIGTERM, which needs --pid; the plant's
    /// --summary-json, written when its run ends): its counters must account for every
    /// datagram sent.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// The configuration the peer runs with (path, goal radius, key file, loop,
    /// middleware, ...).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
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
    #[command(flatten)]
    pub common: Common,
}

/// A valid session run after the fuzzing.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ValidRun {
    pub completed: bool,
    pub reached_goal: bool,
    pub samples: u64,
    pub j: f64,
    pub seconds: f64,
}

/// The fuzzer's result.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FuzzReport {
    pub target: &'static str,
    #[serde(rename = "loop")]
    pub loop_mode: String,
    pub keyed: bool,
    pub seed: u64,
    /// Mutated datagrams sent, and by class.
    pub mutants: u64,
    pub by_class: BTreeMap<&'static str, u64>,
    /// Every datagram sent to the peer (mutants, the valid sessions', the run after) and
    /// every one received from it.
    pub sent: u64,
    pub received: u64,
    /// The valid session's packets sent during the fuzzing, and those answered as they
    /// must be.
    pub probes: u64,
    pub probes_answered: u64,
    pub fuzz_seconds: f64,
    pub datagrams_per_s: f64,
    pub rss: Option<watch::Rss>,
    pub valid_after: ValidRun,
    /// The peer's counters, as its report gives them.
    pub peer: BTreeMap<String, u64>,
    /// Datagrams the kernel dropped at the peer's socket (its receive buffer full;
    /// `/proc/net/udp`), counted with what the peer accounts for.
    pub peer_kernel_drops: u64,
    /// What its counters add up to, against what was sent (`None` without --report).
    pub accounted: Option<bool>,
    /// Failed checks, each one line.
    pub failures: Vec<String>,
}

impl FuzzReport {
    /// An empty report of a campaign against `target` ("plant" or "controller").
    pub fn new(target: &'static str, loop_mode: impl ToString, keyed: bool, seed: u64) -> Self {
        Self {
            target,
            loop_mode: loop_mode.to_string(),
            keyed,
            seed,
            ..Self::default()
        }
    }

    /// The campaign's figures: `mutants` sent of `m`'s classes since `started`, `sent`
    /// datagrams in all.
    pub fn fuzzed(&mut self, started: std::time::Instant, mutants: u64, sent: u64, m: &Mutator) {
        self.fuzz_seconds = started.elapsed().as_secs_f64();
        self.mutants = mutants;
        self.datagrams_per_s = sent as f64 / self.fuzz_seconds.max(1e-9);
        self.by_class = m.made.clone();
    }
}

impl FuzzReport {
    fn text(&self) -> String {
        let mut t = format!(
            "fuzz {}: {} mutants ({} datagrams sent, {} received) in {:.1} s, {:.0} datagrams/s; loop {}, {}, seed {}\n",
            self.target,
            self.mutants,
            self.sent,
            self.received,
            self.fuzz_seconds,
            self.datagrams_per_s,
            self.loop_mode,
            if self.keyed { "keyed" } else { "unkeyed" },
            self.seed
        );
        let classes: Vec<String> = self
            .by_class
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        t += &format!("  classes: {}\n", classes.join(", "));
        t += &format!(
            "  valid session during the fuzzing: {} of {} packets answered\n",
            self.probes_answered, self.probes
        );
        if let Some(r) = &self.rss {
            t += &format!(
                "  pid {}: RSS {} kB at start, {} kB after the warm-up, {} kB at most, {} kB at the end (growth {} kB){}\n",
                r.pid,
                r.start_kb,
                r.warm_kb,
                r.max_kb,
                r.end_kb,
                r.growth_kb,
                if r.exited { "; EXITED" } else { "" }
            );
        }
        let v = &self.valid_after;
        t += &format!(
            "  valid session after: {} (reached goal {}, {} samples, J {:.3}, {:.1} s)\n",
            if v.completed {
                "completed"
            } else {
                "NOT completed"
            },
            v.reached_goal,
            v.samples,
            v.j,
            v.seconds
        );
        if let Some(a) = self.accounted {
            let peer: Vec<String> = self.peer.iter().map(|(k, v)| format!("{k} {v}")).collect();
            t += &format!(
                "  peer's counters: {}, kernel drops {} ({})\n",
                peer.join(", "),
                self.peer_kernel_drops,
                if a {
                    "every datagram accounted for"
                } else {
                    "DO NOT ADD UP"
                }
            );
        }
        for f in &self.failures {
            t += &format!("  FAIL {f}\n");
        }
        t += if self.failures.is_empty() {
            "pass\n"
        } else {
            "FAIL\n"
        };
        t
    }
}

/// Most RSS growth after the warm-up (kB).
pub const RSS_GROWTH_MAX_KB: i64 = 1024;

/// Longest wait for an answer the peer owes (far beyond any loopback round trip).
pub const ANSWER_WAIT: Duration = Duration::from_secs(1);

fn addr(flag: &str, s: &str) -> anyhow::Result<SocketAddr> {
    s.to_socket_addrs()
        .map_err(|e| config_err(format!("{flag} {s}"), e))?
        .next()
        .ok_or_else(|| config_err(format!("{flag} {s}"), "resolves to no address"))
}

pub fn main(cmd: FuzzCmd) -> anyhow::Result<()> {
    let (report, json) = match cmd {
        FuzzCmd::Controller(a) => {
            let c = &a.common;
            if c.report.is_some() && c.pid.is_none() {
                return Err(config_err(
                    "--report",
                    "needs --pid (the controller is stopped to write it)",
                ));
            }
            let resolved = c.scenario.resolve_endpoint()?;
            let target = addr("HOST:PORT", &a.target)?;
            (against_controller::run(target, &resolved, c)?, c.json)
        }
        FuzzCmd::Plant(a) => {
            let c = &a.common;
            let resolved = c.scenario.resolve_endpoint()?;
            let listen = addr("--listen", &a.listen)?;
            let socket =
                UdpSocket::bind(listen).map_err(|e| config_err(format!("--listen {listen}"), e))?;
            // The test harness (and a user's script) waits for this line to start the plant.
            eprintln!(
                "listening on {}",
                socket.local_addr().context("local address")?
            );
            (against_plant::run(socket, &resolved, c)?, c.json)
        }
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.text());
    }
    if !report.failures.is_empty() {
        anyhow::bail!("{} fuzzing checks failed", report.failures.len());
    }
    Ok(())
}

/// The numbers of a report's JSON object `v` (one level, and `drops` as `drops.REASON`).
fn numbers(v: &serde_json::Value) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    if let Some(o) = v.as_object() {
        for (k, x) in o {
            if let Some(n) = x.as_u64() {
                m.insert(k.clone(), n);
            }
        }
        if let Some(d) = o.get("drops").and_then(|d| d.as_object()) {
            for (k, x) in d {
                m.insert(format!("drops.{k}"), x.as_u64().unwrap_or(0));
            }
        }
    }
    m
}

/// Sum of the `drops.*` entries of [`numbers`].
fn drops_total(m: &BTreeMap<String, u64>) -> u64 {
    m.iter()
        .filter(|(k, _)| k.starts_with("drops."))
        .map(|(_, v)| v)
        .sum()
}
