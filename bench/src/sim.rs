//! Benchmark 4: simulation speed. Set A as `docs/RESULTS.md` runs it, "A: iSpace delay,
//! GSM (2-D)": the default scenario of `ispace sim` (`Scenario::default()`: builtin `ispace`
//! path, Ana2, iSpace histogram, GSM with the measured-speed FP, seed 1), in virtual time
//! with `common::sim::run_loop_net` over the same cores and the same network core
//! `ispace sim` uses: simulated seconds per wall second. Then the plant ODE alone, driven
//! by the command sequence that run produced (piecewise constant between ticks, exported as
//! CSV), by the Rust integrator and by SciPy `solve_ivp` (`bench/python/ugv_ivp.py`, same
//! equations from `docs/UGV.md`): the speed ratio, and the largest position difference,
//! which must stay below [`MAX_SCIPY_DIFF_M`]. And the same run as one `ispace sim`
//! process (no options but the seed and the output folder), start-up, gain table and
//! output files included, timed from outside.

use crate::util::{self, Row};
use anyhow::{bail, Context};
use common::controller_core::ControllerCore;
use common::plant_core::PlantCore;
use common::proxy_core::{ProxyCore, ProxyCoreConfig};
use common::rtt::RttPairing;
use common::scenario::{Resolved, Scenario};
use common::ugv::Ugv;
use proto::geom::Command as Cmd;
use std::io::Write;
use std::time::Instant;

/// The command held at each tick: `(t, command)`.
type Commands = Vec<(f64, Cmd)>;

/// Largest position difference (m) between the Rust and the SciPy integration of the same
/// commands for the SciPy row to pass.
pub const MAX_SCIPY_DIFF_M: f64 = 1e-6;

/// What the rows call this run.
const SET_A: &str =
    "Set A (default `ispace sim`: ispace path, iSpace delay, GSM, measured-speed FP)";

/// Set A: the default scenario, its files (none) resolved.
fn set_a_scenario() -> anyhow::Result<Resolved> {
    Resolved::new(Scenario::default(), &mut |f: &str| {
        Err(format!("the default scenario reads no file ({f})"))
    })
    .map_err(|e| anyhow::anyhow!("the default scenario: {e}"))
}

/// One Set-A run as `ispace sim` runs it: (simulated s, wall s of the loop, the command
/// held at each tick).
fn set_a(scenario: &Resolved) -> anyhow::Result<(f64, f64, Commands)> {
    let net = scenario.network_config();
    let model = net.rtt_model().map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut plant = PlantCore::new(
        scenario.plant_config(&common::baseline::weights(scenario)),
        scenario.robot.clone(),
        (*scenario.path).clone(),
    );
    let mut ctrl: ControllerCore<u32> = ControllerCore::new(scenario.controller_config());
    let core = ProxyCoreConfig {
        queue: net.queue,
        ..ProxyCoreConfig::default()
    };
    let pairing = RttPairing::new(model, net.split);
    let mut net = ProxyCore::new(core, net.impairments(), pairing);
    let mut cmds = Vec::with_capacity(4096);
    let t0 = Instant::now();
    common::sim::run_loop_net(&mut plant, &mut ctrl, &mut net, |row| {
        cmds.push((row.t, row.cmd))
    });
    let wall = t0.elapsed().as_secs_f64();
    let s = plant.summary();
    if !s.reached_goal {
        bail!("the Set-A run did not reach the goal");
    }
    Ok((s.j2, wall, cmds))
}

/// The Set-A run as one `ispace sim` process (the default scenario), timed from spawn to
/// exit, output files in `dir`: (simulated s, wall s).
/// `args`: added to the command line (none: the default, every output).
fn process(dir: &std::path::Path, args: &[&str]) -> anyhow::Result<(f64, f64)> {
    let out = dir.join("ispace-sim");
    let mut cmd = std::process::Command::new(util::bin("ispace"));
    cmd.args(["sim", "--quiet", "--seed", "1", "--out"])
        .arg(&out)
        .args(args);
    cmd.env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null());
    let t0 = Instant::now();
    let status = cmd.status().context("running ispace sim")?;
    let wall = t0.elapsed().as_secs_f64();
    if !status.success() {
        bail!("ispace sim failed ({status})");
    }
    let summary = util::read_json(&out.join("summary.json"))?;
    let j2 = summary["j2"].as_f64().context("j2 in summary.json")?;
    Ok((j2, wall))
}

/// Replay a tick-wise command sequence on the Rust model of the scenario's robot, from its
/// path's start pose: poses at every tick.
fn replay(scenario: &Resolved, cmds: &[(f64, Cmd)]) -> Vec<[f64; 4]> {
    let mut u = Ugv::new(scenario.robot.clone(), scenario.path.start_pose());
    let mut out = Vec::with_capacity(cmds.len());
    let pose = |u: &Ugv, t: f64| {
        let p = u.pose();
        [t, p.x, p.y, p.phi]
    };
    out.push(pose(&u, cmds[0].0));
    for w in cmds.windows(2) {
        u.set_command(w[0].1);
        u.step(w[1].0 - w[0].0);
        out.push(pose(&u, w[1].0));
    }
    out
}

pub fn run(repeats: usize, with_python: bool) -> anyhow::Result<Vec<Row>> {
    let scenario = set_a_scenario()?;
    let (loop_row, sim_s, wall, cmds) = in_process(&scenario, repeats)?;
    let mut rows = vec![loop_row, one_process(repeats, sim_s, wall)?];
    // The ODE alone, Rust vs SciPy, on the same command sequence.
    let t0 = Instant::now();
    let mut rust = Vec::new();
    let reps = 20;
    for _ in 0..reps {
        rust = replay(&scenario, &cmds);
    }
    let rust_wall = t0.elapsed().as_secs_f64() / reps as f64;
    rows.push(match with_python {
        true => scipy_row(&scenario, &cmds, &rust, rust_wall)?,
        false => Row::new(
            "4. ODE replay (Rust integrator)",
            "-",
            format!("{:.2} ms for {sim_s:.2} s simulated", rust_wall * 1e3),
            "SciPy not run (--no-python)".into(),
        ),
    });
    Ok(rows)
}

/// The Set-A loop in this process, `repeats` times: its row, the simulated seconds, the
/// median wall time (s), and the commands of the last run.
fn in_process(scenario: &Resolved, repeats: usize) -> anyhow::Result<(Row, f64, f64, Commands)> {
    let mut walls = Vec::new();
    let (mut sim_s, mut cmds) = (0.0, Vec::new());
    for _ in 0..repeats.max(1) {
        let (s, w, c) = set_a(scenario)?;
        walls.push(w);
        sim_s = s;
        cmds = c;
    }
    let wall = util::quantile(&walls, 0.5);
    let speed = sim_s / wall;
    let row = Row::new(
        &format!("4. simulation speed, {SET_A}, 10-state model"),
        ">= 2000x, run <= 10 ms",
        format!(
            "{speed:.0}x ({:.2} ms for {sim_s:.2} s simulated, median of {})",
            wall * 1e3,
            walls.len()
        ),
        "real time: 1x".into(),
    )
    .ratio(speed)
    .pass(speed >= 2000.0 && wall <= 0.010);
    Ok((row, sim_s, wall, cmds))
}

/// The same run as one `ispace sim` process, `repeats` times, interleaved with the process
/// writing `summary.json` alone (what the outputs cost) and with the odometry at every tick
/// (`nav_msgs/Odometry`, two 36-double covariance arrays each: the recording's former
/// layout of the ground truth, for its cost). `sim_s`, `wall`: the in-process run's.
fn one_process(repeats: usize, sim_s: f64, wall: f64) -> anyhow::Result<Row> {
    util::ensure_packages(&["ispace"])?;
    let dir = util::scratch("sim")?;
    let (mut proc_walls, mut bare_walls, mut odom_walls) = (Vec::new(), Vec::new(), Vec::new());
    let mut proc_sim_s = 0.0;
    let (mut mcap_bytes, mut odom_bytes) = (0, 0);
    let mcap = dir.join("ispace-sim").join("run.mcap");
    for _ in 0..repeats.max(1) {
        let (s, w) = process(&dir, &[])?;
        proc_walls.push(w);
        proc_sim_s = s;
        mcap_bytes = std::fs::metadata(&mcap).map_or(0, |m| m.len());
        bare_walls.push(process(&dir, &["--outputs", "summary"])?.1);
        odom_walls.push(process(&dir, &["--odom-every", "1"])?.1);
        odom_bytes = std::fs::metadata(&mcap).map_or(0, |m| m.len());
    }
    if proc_sim_s != sim_s {
        bail!("ispace sim ran another run (J2 {proc_sim_s} s, in-process {sim_s} s)");
    }
    let median = |w: &[f64]| util::quantile(w, 0.5);
    let (proc_wall, bare_wall, odom_wall) = (
        median(&proc_walls),
        median(&bare_walls),
        median(&odom_walls),
    );
    let proc_speed = proc_sim_s / proc_wall;
    Ok(Row::new(
        "4. one `ispace sim` process (default scenario, Set A), start-up and outputs \
         included (same run)",
        ">= 1000x",
        format!(
            "{proc_speed:.0}x ({:.2} ms, median of {}; run.mcap {:.2} MB)",
            proc_wall * 1e3,
            proc_walls.len(),
            mcap_bytes as f64 * 1e-6
        ),
        format!(
            "in-process loop {:.2} ms; the process with `--outputs summary` {:.2} ms \
             ({:.0}x); with `--odom-every 1` {:.2} ms ({:.0}x, run.mcap {:.2} MB)",
            wall * 1e3,
            bare_wall * 1e3,
            proc_sim_s / bare_wall,
            odom_wall * 1e3,
            proc_sim_s / odom_wall,
            odom_bytes as f64 * 1e-6
        ),
    )
    .ratio(proc_speed)
    .pass(proc_speed >= 1000.0))
}

/// The ODE on the commands `cmds` by SciPy `solve_ivp` (Radau) against the Rust replay
/// `rust` (which took `rust_wall` s): the speed ratio and the largest position difference.
fn scipy_row(
    scenario: &Resolved,
    cmds: &[(f64, Cmd)],
    rust: &[[f64; 4]],
    rust_wall: f64,
) -> anyhow::Result<Row> {
    let dir = util::scratch("sim")?;
    let (out, py_wall) = solve_ivp(scenario, cmds, &dir)?;
    let (maxd, compared) = largest_difference(&std::fs::read_to_string(&out)?, rust);
    let ratio = py_wall / rust_wall;
    Ok(Row::new(
        "4. ODE on the same commands: Rust vs SciPy solve_ivp (Radau)",
        "ratio >= 100, largest position difference < 1e-6 m",
        format!(
            "Rust {:.2} ms; largest position difference {:.2e} m over {compared} of {} \
             ticks",
            rust_wall * 1e3,
            maxd,
            rust.len()
        ),
        format!("SciPy {:.0} ms", py_wall * 1e3),
    )
    .ratio(ratio)
    .pass(ratio >= 100.0 && maxd < MAX_SCIPY_DIFF_M))
}

/// `bench/python/ugv_ivp.py` on `cmds` (written to `dir` as CSV with the robot's
/// parameters): the CSV it wrote and its wall time (s).
fn solve_ivp(
    scenario: &Resolved,
    cmds: &[(f64, Cmd)],
    dir: &std::path::Path,
) -> anyhow::Result<(std::path::PathBuf, f64)> {
    let csv = dir.join("commands.csv");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&csv)?);
    writeln!(f, "t,v_ref,omega_ref")?;
    for (t, c) in cmds {
        writeln!(f, "{t:.9},{:.17e},{:.17e}", c.v, c.omega)?;
    }
    f.flush()?;
    let params = dir.join("params.json");
    let start = scenario.path.start_pose();
    std::fs::write(
        &params,
        serde_json::json!({"params": scenario.robot, "pose": [start.x, start.y, start.phi]})
            .to_string(),
    )?;
    let out = dir.join("scipy.csv");
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("python/ugv_ivp.py");
    ensure_scipy()?;
    let o = std::process::Command::new("python3")
        .arg(&script)
        .arg(&params)
        .arg(&csv)
        .arg(&out)
        .output()
        .context("running python3")?;
    if !o.status.success() {
        bail!("ugv_ivp.py failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let stdout = String::from_utf8_lossy(&o.stdout);
    let py_wall: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("wall_s "))
        .context("wall_s line")?
        .trim()
        .parse()?;
    Ok((out, py_wall))
}

/// The largest position difference between SciPy's CSV `text` and the Rust poses over
/// every tick, and the ticks compared; a tick SciPy did not give (or gave unreadable)
/// counts as a difference of infinity.
fn largest_difference(text: &str, rust: &[[f64; 4]]) -> (f64, usize) {
    let mut maxd: f64 = 0.0;
    let mut compared = 0usize;
    for (l, r) in text.lines().skip(1).zip(rust.iter()) {
        let v: Vec<f64> = l.split(',').filter_map(|x| x.parse().ok()).collect();
        let d = if v.len() >= 3 {
            ((v[1] - r[1]).powi(2) + (v[2] - r[2]).powi(2)).sqrt()
        } else {
            f64::INFINITY
        };
        maxd = maxd.max(if d.is_nan() { f64::INFINITY } else { d });
        compared += 1;
    }
    if compared < rust.len() {
        maxd = f64::INFINITY;
    }
    (maxd, compared)
}

/// `pip install scipy` when it is missing (the bench's only setup step).
fn ensure_scipy() -> anyhow::Result<()> {
    let ok = std::process::Command::new("python3")
        .args(["-c", "import scipy, numpy"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok {
        return Ok(());
    }
    eprintln!("bench: installing scipy with pip");
    let st = std::process::Command::new("python3")
        .args(["-m", "pip", "install", "--quiet", "scipy", "numpy"])
        .status()?;
    if !st.success() {
        bail!("pip install scipy failed");
    }
    Ok(())
}
