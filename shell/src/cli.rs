//! The scenario's command line, shared by every binary: `--scenario FILE` and one flag per
//! scenario setting, in four argument groups (run, plant, controller, network). Each group
//! applies itself onto a [`Scenario`]: the file (or the defaults) first, then every flag
//! given. A binary flattens [`ScenarioArgs`] and adds only its own I/O flags.
//!
//! The defaults shown by `--help` are read from `Scenario::default()`, where they are
//! declared; a flag has no default of its own.

use crate::exit::config_err;
use clap::Args;
use common::cost::CostWeights;
use common::gsm::{FpSource, GainTable};
use common::rtt::{parse_seconds, DirImpairments, Gilbert, RateLimit, RttSpec, SplitPolicy};
use common::scenario::{LoopMode, MiddlewareKind, Resolved, Scenario, TrackerName};
use std::fmt::Display;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::OnceLock;

/// The default scenario (for the `[default: ...]` of `--help`).
fn d() -> &'static Scenario {
    static D: OnceLock<Scenario> = OnceLock::new();
    D.get_or_init(Scenario::default)
}

fn h(text: &str, default: impl Display) -> String {
    format!("{text} [default: {default}]")
}

/// Every scenario setting as a flag, and `--scenario FILE`.
#[derive(Args, Debug, Clone, Default)]
pub struct ScenarioArgs {
    /// Scenario file (TOML, docs/ARCHITECTURE.md): every setting of the run; the flags
    /// given override it. `ispace run` writes the one it ran as OUT/scenario.toml.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub run: RunFlags,
    #[command(flatten)]
    pub plant: PlantFlags,
    #[command(flatten)]
    pub controller: ControllerFlags,
    #[command(flatten)]
    pub network: NetworkFlags,
}

impl ScenarioArgs {
    /// The scenario: the file (or the defaults), every flag given applied onto it,
    /// validated. Files the scenario file names are relative to its folder; files the
    /// flags name, to the working directory.
    pub fn scenario(&self) -> anyhow::Result<Scenario> {
        let mut s = match &self.scenario {
            None => Scenario::default(),
            Some(p) => {
                let what = format!("--scenario {}", p.display());
                let text = std::fs::read_to_string(p).map_err(|e| config_err(&what, e))?;
                let mut s = Scenario::parse_toml(&text).map_err(|e| config_err(&what, e))?;
                let dir = p.parent().unwrap_or(std::path::Path::new(""));
                s.map_files(|name| dir.join(name).display().to_string());
                s
            }
        };
        self.apply(&mut s);
        s.validate().map_err(|e| config_err("scenario", e))?;
        Ok(s)
    }

    /// Apply every flag given onto `s`.
    pub fn apply(&self, s: &mut Scenario) {
        self.run.apply(s);
        self.plant.apply(s);
        self.controller.apply(s);
        self.network.apply(s);
    }

    /// The scenario with its files read ([`crate::load::resolve`]).
    pub fn resolve(&self) -> anyhow::Result<Resolved> {
        crate::load::resolve(self.scenario()?)
    }

    /// The scenario with the files of the plant and the controller read (all but the RTT
    /// law's, [`crate::load::resolve_endpoint`]).
    pub fn resolve_endpoint(&self) -> anyhow::Result<Resolved> {
        crate::load::resolve_endpoint(self.scenario()?)
    }
}

fn set<T: Clone>(dst: &mut T, v: &Option<T>) {
    if let Some(v) = v {
        *dst = v.clone();
    }
}

/// Settings of the whole run.
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Scenario")]
pub struct RunFlags {
    #[arg(long, help = h("Path: builtin name (ispace, turn90, halfcircle) or a path file", &d().path))]
    pub path: Option<String>,
    /// Robot parameters: `ana2` or a robot TOML file [default: ana2].
    #[arg(long)]
    pub robot: Option<String>,
    #[arg(long, help = h("Seed of the delay law and impairments (and of the camera noise with --noise)", d().seed))]
    pub seed: Option<u64>,
    #[arg(long, allow_hyphen_values = true, help = h("Arrival radius at the end of the path (m), for plant and controller", d().goal_radius))]
    pub goal_radius: Option<f64>,
    /// Shared key file: plant and controller authenticate every packet (HMAC-SHA256).
    #[arg(long)]
    pub key_file: Option<String>,
}

impl RunFlags {
    fn apply(&self, s: &mut Scenario) {
        set(&mut s.path, &self.path);
        if let Some(r) = &self.robot {
            s.robot = common::scenario::RobotSource::Named(r.clone());
        }
        set(&mut s.seed, &self.seed);
        set(&mut s.goal_radius, &self.goal_radius);
        if let Some(k) = &self.key_file {
            s.key_file = Some(k.clone());
        }
    }
}

fn weights(s: &str) -> Result<CostWeights, String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    match parts[..] {
        [w1, w2] => Ok(CostWeights { w1, w2 }),
        _ => Err("expected two non-negative numbers w1,w2".into()),
    }
}

/// The plant's settings.
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Scenario: plant")]
pub struct PlantFlags {
    #[arg(long, allow_hyphen_values = true, help = h("Sampling period T (s)", d().plant.period))]
    pub period: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Stop the robot when no command has been applied for this long (s)", d().plant.watchdog))]
    pub watchdog: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Resend timeout before any RTT is known (s); then derived from the measured RTTs (srtt + 4 rttvar, at least 1.25 srtt, within 50 ms..1 s)", d().plant.resend_initial))]
    pub resend_initial: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Give up after this long (s)", d().plant.max_time))]
    pub max_time: Option<f64>,
    /// Add the iSpace camera noise to the measured pose, seeded by --seed (`--noise=false`
    /// turns off a scenario file's).
    #[arg(long, num_args = 0..=1, default_missing_value = "true", value_name = "BOOL")]
    pub noise: Option<bool>,
    /// Cost weights `w1,w2` for J [default: normalised on the path's own no-delay run].
    #[arg(long, value_parser = weights, allow_hyphen_values = true)]
    pub weights: Option<CostWeights>,
    #[arg(long = "loop", value_parser = parse_with(LoopMode::from_str), help = h("The loop: stop-and-wait (a sample once the last was answered, or its resend timeout passed) or periodic (a sample every period, every sample answered, several commands in flight); docs/PROTOCOL.md", d().plant.loop_mode))]
    pub loop_mode: Option<LoopMode>,
}

impl PlantFlags {
    fn apply(&self, s: &mut Scenario) {
        let p = &mut s.plant;
        set(&mut p.period, &self.period);
        set(&mut p.watchdog, &self.watchdog);
        set(&mut p.resend_initial, &self.resend_initial);
        set(&mut p.max_time, &self.max_time);
        set(&mut p.noise, &self.noise);
        set(&mut p.loop_mode, &self.loop_mode);
        if self.weights.is_some() {
            p.weights = self.weights;
        }
    }
}

fn parse_with<T: 'static, E: Display + 'static>(
    f: fn(&str) -> Result<T, E>,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
    move |s| f(s).map_err(|e| e.to_string())
}

fn middleware(s: &str) -> Result<MiddlewareKind, String> {
    s.parse()
        .map_err(|e: common::middleware::registry::UnknownMiddleware| e.to_string())
}

/// The controller's settings.
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Scenario: controller")]
pub struct ControllerFlags {
    #[arg(long, value_parser = middleware, help = h(&format!("Middleware: {}; docs/ARENA.md", MiddlewareKind::help_table()), d().controller.middleware))]
    pub middleware: Option<MiddlewareKind>,
    #[arg(long, value_parser = parse_with(GainTable::parse), help = h("Gain table of the GS: 2d, bisection, kappa=K or tau=T", &d().controller.gain_table))]
    pub gain_table: Option<GainTable>,
    #[arg(long, allow_hyphen_values = true, help = h("GS tolerance epsilon (m)", d().controller.epsilon))]
    pub epsilon: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Top speed K_max the GS schedules below (m/s)", d().controller.k_max))]
    pub k_max: Option<f64>,
    /// NTE window (number of RTTs) [default: the middleware's].
    #[arg(long)]
    pub nte_window: Option<usize>,
    #[arg(long, value_parser = parse_with(FpSource::from_str), help = h("FP velocity source: measured (the wheel speeds the plant reports), reference (the command being applied, the dissertation's literal FP) or model (the full robot model run forward; what gsm+ always uses)", d().controller.fp_source))]
    pub fp_source: Option<FpSource>,
    /// Look-ahead GS: also schedule on the tightest path curvature the robot can reach
    /// before its next command acts.
    #[arg(long, num_args = 0..=1, default_missing_value = "true", value_name = "BOOL")]
    pub gs_look_ahead: Option<bool>,
    #[arg(long, allow_hyphen_values = true, help = h("The playout middleware's constant loop delay (s): the plant holds each command until this long after its sample (also hold's command interval)", d().controller.playout_delay))]
    pub playout_delay: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("The speed middleware's distance per delay (m): |v| <= this / tau_hat", d().controller.speed_tolerance))]
    pub speed_tolerance: Option<f64>,
    /// Path tracker: qc (Quadratic Curve), pp (Pure Pursuit) or vp (Vector Pursuit,
    /// docs/TRACKERS.md) [default: qc].
    #[arg(long, value_parser = parse_with(TrackerName::from_str))]
    pub tracker: Option<TrackerName>,
    #[arg(long, allow_hyphen_values = true, help = h("QC speed gain alpha (m/s)", d().controller.tracker.qc.alpha))]
    pub alpha: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("QC largest look-ahead d_max (m)", d().controller.tracker.qc.d_max))]
    pub qc_d_max: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("QC smallest look-ahead d_min (m)", d().controller.tracker.qc.d_min))]
    pub qc_d_min: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("QC look-ahead decay beta", d().controller.tracker.qc.beta))]
    pub qc_beta: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Pure Pursuit look-ahead (m)", d().controller.tracker.pp.d0))]
    pub pp_d0: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Pure Pursuit speed (m/s)", d().controller.tracker.pp.speed))]
    pub pp_speed: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Vector Pursuit look-ahead (m)", d().controller.tracker.vp.d0))]
    pub vp_d0: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Vector Pursuit speed (m/s)", d().controller.tracker.vp.speed))]
    pub vp_speed: Option<f64>,
    #[arg(long, allow_hyphen_values = true, help = h("Vector Pursuit gain k: rotation-screw correction time over translation-screw correction time; > 1, inf gives Pure Pursuit", d().controller.tracker.vp.k))]
    pub vp_k: Option<f64>,
    #[arg(long, help = h("Most plants served at once", d().controller.max_sessions))]
    pub max_sessions: Option<usize>,
    #[arg(long, allow_hyphen_values = true, help = h("Forget a plant unheard-of for this long (s)", d().controller.session_idle))]
    pub session_idle: Option<f64>,
    #[arg(long, help = h("Handling time a session may take per second (s); beyond it its samples are dropped (cpu_budget)", d().controller.cpu_budget))]
    pub cpu_budget: Option<f64>,
    #[arg(long, help = h("Most sessions of one source address (an IPv6 /64) without a key (source_session_cap)", d().controller.max_sessions_per_source))]
    pub max_sessions_per_source: Option<usize>,
    #[arg(long, help = h("Datagrams a second one source address may send outside its sessions: first contacts, new plant ids, cookie requests (source_rate)", d().controller.source_rate))]
    pub source_rate: Option<f64>,
}

impl ControllerFlags {
    fn apply(&self, s: &mut Scenario) {
        let c = &mut s.controller;
        set(&mut c.middleware, &self.middleware);
        set(&mut c.gain_table, &self.gain_table);
        set(&mut c.epsilon, &self.epsilon);
        set(&mut c.k_max, &self.k_max);
        if self.nte_window.is_some() {
            c.nte_window = self.nte_window;
        }
        set(&mut c.fp_source, &self.fp_source);
        set(&mut c.gs_look_ahead, &self.gs_look_ahead);
        set(&mut c.playout_delay, &self.playout_delay);
        set(&mut c.speed_tolerance, &self.speed_tolerance);
        set(&mut c.max_sessions, &self.max_sessions);
        set(&mut c.session_idle, &self.session_idle);
        set(&mut c.cpu_budget, &self.cpu_budget);
        set(
            &mut c.max_sessions_per_source,
            &self.max_sessions_per_source,
        );
        set(&mut c.source_rate, &self.source_rate);
        let t = &mut c.tracker;
        set(&mut t.kind, &self.tracker);
        set(&mut t.qc.alpha, &self.alpha);
        set(&mut t.qc.d_max, &self.qc_d_max);
        set(&mut t.qc.d_min, &self.qc_d_min);
        set(&mut t.qc.beta, &self.qc_beta);
        set(&mut t.pp.d0, &self.pp_d0);
        set(&mut t.pp.speed, &self.pp_speed);
        set(&mut t.vp.d0, &self.vp_d0);
        set(&mut t.vp.speed, &self.vp_speed);
        set(&mut t.vp.k, &self.vp_k);
    }
}

fn on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        other => Err(format!("`{other}` (expected on or off)")),
    }
}

/// The network's settings: the delay law and the impairments. Each impairment flag sets
/// both directions; its `-up` / `-down` form sets one and wins over the other.
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Scenario: network")]
pub struct NetworkFlags {
    #[arg(long, value_parser = parse_with(RttSpec::parse), help = h("RTT law: none, builtin:ispace, builtin:regimes, hist:FILE, trace:FILE (one column, or t_s rtt_s), ping:FILE (ping -D output) or const:SECONDS", &d().network.rtt))]
    pub rtt: Option<RttSpec>,
    #[arg(long, value_parser = parse_with(parse_seconds), allow_hyphen_values = true, help = h("Constant added to every RTT, seconds (e.g. 0.35 or 350ms)", d().network.extra_delay))]
    pub extra_delay: Option<f64>,
    #[arg(long, value_parser = parse_with(SplitPolicy::parse), help = h("How each RTT is split between the directions: uplink, downlink or fraction:F (F on the uplink)", d().network.split))]
    pub split: Option<SplitPolicy>,
    #[arg(long, help = h("Most datagrams waiting in the network for release", d().network.queue))]
    pub queue: Option<usize>,
    /// Random loss probability (e.g. 0.05).
    #[arg(long, allow_hyphen_values = true)]
    pub loss: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub loss_up: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub loss_down: Option<f64>,
    /// Gilbert-Elliott bursty loss `p,r[,h,k]`: P(good->bad), P(bad->good), loss
    /// probability in bad (default 1) and in good (default 0).
    #[arg(long, value_parser = parse_with(Gilbert::parse))]
    pub gilbert: Option<Gilbert>,
    #[arg(long, value_parser = parse_with(Gilbert::parse))]
    pub gilbert_up: Option<Gilbert>,
    #[arg(long, value_parser = parse_with(Gilbert::parse))]
    pub gilbert_down: Option<Gilbert>,
    /// Probability that a datagram is delivered twice.
    #[arg(long, allow_hyphen_values = true)]
    pub duplicate: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub duplicate_up: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub duplicate_down: Option<f64>,
    /// Probability that a datagram gets one bit flipped.
    #[arg(long, allow_hyphen_values = true)]
    pub corrupt: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub corrupt_up: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub corrupt_down: Option<f64>,
    /// `on` (default): jitter may reorder; `off`: FIFO, keep arrival order.
    #[arg(long, value_parser = on_off)]
    pub reorder: Option<bool>,
    #[arg(long, value_parser = on_off)]
    pub reorder_up: Option<bool>,
    #[arg(long, value_parser = on_off)]
    pub reorder_down: Option<bool>,
    /// Rate limit in bytes per second (a bottleneck queue before the delay).
    #[arg(long, allow_hyphen_values = true)]
    pub rate: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub rate_up: Option<f64>,
    #[arg(long, allow_hyphen_values = true)]
    pub rate_down: Option<f64>,
    #[arg(long, help = h("Most datagrams waiting in the rate limiter's queue", RateLimit::DEFAULT_QUEUE))]
    pub rate_queue: Option<usize>,
}

/// The value for one direction: its own flag, else the both-ways flag.
fn pick<T: Clone>(both: &Option<T>, up: &Option<T>, down: &Option<T>, is_up: bool) -> Option<T> {
    if is_up { up } else { down }
        .clone()
        .or_else(|| both.clone())
}

impl NetworkFlags {
    fn apply(&self, s: &mut Scenario) {
        let n = &mut s.network;
        set(&mut n.rtt, &self.rtt);
        set(&mut n.extra_delay, &self.extra_delay);
        set(&mut n.split, &self.split);
        set(&mut n.queue, &self.queue);
        self.apply_dir(&mut n.up, true);
        self.apply_dir(&mut n.down, false);
    }

    fn apply_dir(&self, d: &mut DirImpairments, up: bool) {
        set(
            &mut d.loss,
            &pick(&self.loss, &self.loss_up, &self.loss_down, up),
        );
        if let Some(g) = pick(&self.gilbert, &self.gilbert_up, &self.gilbert_down, up) {
            d.gilbert = Some(g);
        }
        set(
            &mut d.duplicate,
            &pick(
                &self.duplicate,
                &self.duplicate_up,
                &self.duplicate_down,
                up,
            ),
        );
        set(
            &mut d.corrupt,
            &pick(&self.corrupt, &self.corrupt_up, &self.corrupt_down, up),
        );
        set(
            &mut d.reorder,
            &pick(&self.reorder, &self.reorder_up, &self.reorder_down, up),
        );
        if let Some(bytes_per_s) = pick(&self.rate, &self.rate_up, &self.rate_down, up) {
            let queue = d.rate.map_or(RateLimit::DEFAULT_QUEUE, |r| r.queue);
            d.rate = Some(RateLimit { bytes_per_s, queue });
        }
        if let (Some(q), Some(r)) = (self.rate_queue, d.rate.as_mut()) {
            r.queue = q;
        }
    }
}

/// Flags of `cmd` or of any of its subcommands that clash: two arguments with one id, one
/// `--long` or one `-s`. clap checks the same only in debug builds; this runs in any, so
/// the release test suite catches a clash that flattening argument groups brings.
pub fn flag_clashes(cmd: &clap::Command) -> Vec<String> {
    let mut out = Vec::new();
    let name = cmd.get_name();
    let mut seen: Vec<(String, String)> = Vec::new();
    for a in cmd.get_arguments() {
        let keys = [
            Some(format!("id {}", a.get_id())),
            a.get_long().map(|l| format!("--{l}")),
            a.get_short().map(|c| format!("-{c}")),
        ];
        for k in keys.into_iter().flatten() {
            match seen.iter().find(|(key, _)| *key == k) {
                Some((_, other)) => out.push(format!("{name}: {k} is {other} and {}", a.get_id())),
                None => seen.push((k, a.get_id().to_string())),
            }
        }
    }
    for sub in cmd.get_subcommands() {
        out.extend(flag_clashes(sub));
    }
    out
}

/// Panic with every clash of `C`'s command line ([`flag_clashes`]): each binary's test.
pub fn assert_no_flag_clashes<C: clap::CommandFactory>() {
    let clashes = flag_clashes(&C::command());
    assert!(clashes.is_empty(), "flags that clash: {clashes:?}");
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        s: ScenarioArgs,
    }

    /// Every compensator of the registry is a `--middleware` value, is listed in `--help`
    /// and is a scenario file's `controller.middleware`: a new compensator needs nothing
    /// here.
    #[test]
    fn every_registered_compensator_reaches_the_flag_the_help_and_the_file() {
        use clap::CommandFactory;
        let help = Cli::command().render_long_help().to_string();
        for k in MiddlewareKind::all() {
            let name = k.as_str();
            let s = parse(&["--middleware", name]).unwrap();
            assert_eq!(s.controller.middleware, k);
            assert!(help.contains(name), "--help lacks {name}");
            let toml = format!("[controller]\nmiddleware = \"{name}\"\n");
            let f = Scenario::from_toml(&toml).unwrap();
            assert_eq!(f.controller.middleware, k);
        }
    }

    /// Every flag the scenario's errors name (`common::scenario::FLAGS`) is a flag of the
    /// command line.
    #[test]
    fn every_flag_an_error_names_is_a_flag_of_the_command_line() {
        use clap::CommandFactory;
        let cmd = Cli::command();
        let longs: Vec<String> = cmd
            .get_arguments()
            .filter_map(|a| a.get_long().map(|l| format!("--{l}")))
            .collect();
        for (key, flag) in common::scenario::FLAGS {
            assert!(longs.iter().any(|l| l == flag), "{flag} ({key}) is no flag");
        }
    }

    fn parse(argv: &[&str]) -> anyhow::Result<Scenario> {
        Cli::try_parse_from(std::iter::once("t").chain(argv.iter().copied()))?
            .s
            .scenario()
    }

    #[test]
    fn no_flag_is_the_default_scenario() {
        assert_eq!(parse(&[]).unwrap(), Scenario::default());
    }

    #[test]
    fn flags_override_the_file_and_per_direction_flags_win() {
        let dir = std::env::temp_dir().join(format!("ispace-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("s.toml");
        std::fs::write(&f, "seed = 4\n[plant]\nperiod = 0.02\nnoise = true\n").unwrap();
        let fs = f.display().to_string();
        let s = parse(&[
            "--scenario",
            &fs,
            "--seed",
            "9",
            "--noise=false",
            "--loss",
            "0.1",
            "--loss-down",
            "0",
            "--rate",
            "1000",
            "--rate-queue",
            "3",
            "--tracker",
            "vp",
            "--vp-k",
            "inf",
        ])
        .unwrap();
        assert_eq!((s.seed, s.plant.period, s.plant.noise), (9, 0.02, false));
        assert_eq!((s.network.up.loss, s.network.down.loss), (0.1, 0.0));
        assert_eq!(s.network.up.rate.unwrap().queue, 3);
        assert_eq!(s.controller.tracker.vp.k, f64::INFINITY);
        assert_eq!(s.controller.tracker.kind, TrackerName::Vp);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn files_in_a_scenario_file_are_relative_to_its_folder() {
        let dir = std::env::temp_dir().join(format!("ispace-cli-rel-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        std::fs::write(dir.join("sub/line.csv"), "x,y\n0,0\n2,0\n").unwrap();
        std::fs::write(dir.join("sub/s.toml"), "path = \"line.csv\"\n").unwrap();
        let f = dir.join("sub/s.toml").display().to_string();
        let r = Cli::try_parse_from(["t", "--scenario", &f])
            .unwrap()
            .s
            .resolve()
            .unwrap();
        assert!((r.path.length() - 2.0).abs() < 1e-12);
        // A flag's file is the working directory's: this one does not exist there.
        let e = Cli::try_parse_from(["t", "--scenario", &f, "--path", "line.csv"])
            .unwrap()
            .s
            .resolve()
            .unwrap_err();
        assert!(format!("{e:#}").contains("line.csv"), "{e:#}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bad_values_name_their_flag() {
        // The whole message of the check that rejects each value (the validator's, or the
        // value parser's for a value of the wrong form), so a value clap rejected for
        // another reason (`--period -1` read as a flag) would not pass.
        for (argv, flag) in [
            (
                &["--period=-1"][..],
                "--period (plant.period): -1 must be in (0, 1] s",
            ),
            (
                &["--period", "-1"][..],
                "--period (plant.period): -1 must be in (0, 1] s",
            ),
            (
                &["--loss-up", "1.5"][..],
                "--loss/--loss-up (network.up.loss): 1.5 must be a probability in [0, 1]",
            ),
            (
                &["--vp-k", "1", "--tracker", "vp"][..],
                "--vp-k (controller.tracker.vp.k): 1 must be > 1",
            ),
            (
                &["--weights", "1"][..],
                "'--weights <WEIGHTS>': expected two non-negative numbers w1,w2",
            ),
            (
                &["--rtt", "gauss:1"][..],
                "invalid rtt spec 'gauss:1': unknown kind",
            ),
            (
                &["--reorder", "maybe"][..],
                "'--reorder <REORDER>': `maybe` (expected on or off)",
            ),
        ] {
            let e = format!("{:#}", parse(argv).unwrap_err());
            assert!(e.contains(flag), "{argv:?}: {e}");
        }
    }
}
