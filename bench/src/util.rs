//! Shared helpers of the benchmarks: clocks comparable across processes, sibling binaries,
//! child processes, quantiles, the result table.

use anyhow::{bail, Context};
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `CLOCK_MONOTONIC` in ns: the same clock in every process of the machine.
pub fn mono_ns() -> i128 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

fn clock_ns(id: libc::clockid_t) -> i128 {
    // SAFETY: clock_gettime writes the timespec we own.
    let mut ts: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe { libc::clock_gettime(id, &mut ts) };
    ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128
}

/// `CLOCK_REALTIME - CLOCK_MONOTONIC` (ns), from the tightest of 50 back-to-back reads:
/// converts the kernel's `SO_TIMESTAMPNS` arrival stamps to the monotonic clock.
pub fn realtime_minus_mono() -> i128 {
    let mut best = (i128::MAX, 0i128);
    for _ in 0..50 {
        let a = mono_ns();
        let r = clock_ns(libc::CLOCK_REALTIME);
        let b = mono_ns();
        if b - a < best.0 {
            best = (b - a, r - (a + b) / 2);
        }
    }
    best.1
}

/// Sleep to within ~150 us of `at`, then spin to it.
pub fn wait_until(at: Instant) {
    loop {
        let now = Instant::now();
        if now >= at {
            return;
        }
        let left = at - now;
        if left > Duration::from_micros(400) {
            std::thread::sleep(left - Duration::from_micros(300));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// A sibling binary in this executable's target folder.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let dir = exe.parent().map(|d| d.to_path_buf()).unwrap_or_default();
    // Under `cargo test` the executable is in target/<profile>/deps.
    if dir.ends_with("deps") {
        return dir.parent().unwrap_or(&dir).join(name);
    }
    dir.join(name)
}

/// The `netem-proxy` binary the benchmarks run: `$BENCH_NETEM_PROXY` if set (to compare
/// another build in the same conditions), else the sibling binary.
pub fn proxy_bin() -> PathBuf {
    under_test("netem-proxy", "BENCH_NETEM_PROXY")
}

/// The `controller` binary the benchmarks run: `$BENCH_CONTROLLER` if set (another build,
/// or a wrapper adding flags such as `--no-realtime`), else the sibling binary.
pub fn controller_bin() -> PathBuf {
    under_test("controller", "BENCH_CONTROLLER")
}

/// The binaries under test this run used, one line each, in order of first use: printed
/// above the result table ([`print_table`]).
static UNDER_TEST: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());

/// `$var` if set, else the sibling binary `name`; noted for the table's header.
fn under_test(name: &str, var: &str) -> PathBuf {
    let (path, from) = match std::env::var_os(var) {
        Some(p) => (PathBuf::from(p), format!("from {var}")),
        None => (bin(name), format!("the sibling binary; {var} unset")),
    };
    let line = format!("{name} under test: {} ({from})", path.display());
    let mut seen = UNDER_TEST.lock().unwrap_or_else(|e| e.into_inner());
    if !seen.contains(&line) {
        eprintln!("bench: {line}");
        seen.push(line);
    }
    path
}

/// The lines naming the binaries under test that this run used so far.
pub fn under_test_lines() -> Vec<String> {
    UNDER_TEST.lock().unwrap_or_else(|e| e.into_inner()).clone()
}

/// Build plant, controller and netem-proxy in our profile when cargo started us.
pub fn ensure_built() -> anyhow::Result<()> {
    ensure_packages(&["plant", "controller", "netem-proxy"])
}

/// Build the binaries of `packages` in our profile when cargo started us.
pub fn ensure_packages(packages: &[&str]) -> anyhow::Result<()> {
    let Ok(cargo) = std::env::var("CARGO") else {
        return Ok(());
    };
    let profile_dir = bin("plant");
    let profile = profile_dir
        .parent()
        .and_then(|d| d.file_name())
        .and_then(|n| n.to_str())
        .unwrap_or("release")
        .to_string();
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--quiet"]);
    match profile.as_str() {
        "debug" => {}
        "release" => {
            cmd.arg("--release");
        }
        p => {
            cmd.args(["--profile", p]);
        }
    }
    for p in packages {
        cmd.args(["-p", p]);
    }
    if !cmd.status().context("cargo build")?.success() {
        bail!("building {} failed", packages.join(", "));
    }
    Ok(())
}

/// A child that printed `listening on ADDR` on stdout.
pub struct Server {
    pub child: Child,
    pub addr: SocketAddr,
    pub stdout: BufReader<std::process::ChildStdout>,
}

/// The controller under test for a fleet of `n` plants (room for all their sessions),
/// writing its report to `report`.
pub fn fleet_controller(n: usize, report: &std::path::Path) -> Command {
    let mut c = Command::new(controller_bin());
    c.args([
        "--listen",
        "127.0.0.1:0",
        "--max-sessions",
        &(n + 16).to_string(),
        // Every plant of the fleet comes from this host's one address.
        "--max-sessions-per-source",
        &(n + 16).to_string(),
        "--source-rate",
        &(100 * (n + 16)).to_string(),
    ])
    .arg("--report-json")
    .arg(report);
    c
}

/// Start `cmd` and wait for its `listening on ADDR` line.
pub fn spawn_server(mut cmd: Command) -> anyhow::Result<Server> {
    cmd.stdout(Stdio::piped()).stderr(Stdio::inherit());
    if std::env::var_os("RUST_LOG").is_none() {
        cmd.env("RUST_LOG", "warn");
    }
    let mut child = cmd.spawn().with_context(|| format!("starting {cmd:?}"))?;
    let mut stdout = BufReader::new(child.stdout.take().context("stdout")?);
    let mut line = String::new();
    loop {
        line.clear();
        if stdout.read_line(&mut line)? == 0 {
            let _ = child.kill();
            bail!("{cmd:?} exited before listening");
        }
        if let Some(a) = line.trim().strip_prefix("listening on ") {
            let addr = a.parse().with_context(|| format!("bad address {a}"))?;
            return Ok(Server {
                child,
                addr,
                stdout,
            });
        }
    }
}

impl Server {
    /// Each line the child prints up to `end` (or its end of output) handed to `each`; then
    /// wait for the child to exit.
    pub fn lines_until_end(
        mut self,
        mut each: impl FnMut(&str) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let mut line = String::new();
        loop {
            line.clear();
            if self.stdout.read_line(&mut line)? == 0 || line.trim() == "end" {
                break;
            }
            each(&line)?;
        }
        self.child.wait()?;
        Ok(())
    }
}

/// SIGTERM the child and wait for it.
pub fn terminate(child: &mut Child) -> anyhow::Result<()> {
    // SAFETY: signalling our own child by its pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let st = child.wait()?;
    if !st.success() {
        bail!("child exited with {st}");
    }
    Ok(())
}

/// Peak resident set (`VmHWM`) of a process, in KiB.
pub fn vm_hwm_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// The controller's time figures from its `--report-json` (s; NaN where missing, e.g. no
/// kernel stamps): `arrival_to_send` (kernel arrival stamp to the reply handed to
/// `sendmmsg`, what the verdicts judge) and its components `wake` (arrival to the core
/// taking the datagram) and `handling` (the core taking it to the send).
pub struct ControllerTimes {
    pub arrival_p50: f64,
    pub arrival_p99: f64,
    pub wake_p99: f64,
    pub handling_p50: f64,
    pub handling_p99: f64,
}

impl ControllerTimes {
    pub fn from_report(r: &serde_json::Value) -> Self {
        let get = |k: &str, q: &str| r[k][q].as_f64().unwrap_or(f64::NAN);
        Self {
            arrival_p50: get("arrival_to_send", "p50"),
            arrival_p99: get("arrival_to_send", "p99"),
            wake_p99: get("wake", "p99"),
            handling_p50: get("handling", "p50"),
            handling_p99: get("handling", "p99"),
        }
    }

    /// The arrival-to-send figures, then their components.
    pub fn describe(&self) -> String {
        format!(
            "arrival to send p99 {} (p50 {}; of which wake-up p99 {}, handling p99 {} / p50 {})",
            us(self.arrival_p99),
            us(self.arrival_p50),
            us(self.wake_p99),
            us(self.handling_p99),
            us(self.handling_p50)
        )
    }
}

/// Quantile of unsorted data (sorts a copy).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(|a, b| a.total_cmp(b));
    common::stats::quantile_sorted(&s, q)
}

/// A scratch folder for one benchmark.
pub fn scratch(name: &str) -> anyhow::Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("ispace-bench-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// Read a JSON file.
pub fn read_json(p: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let t = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&t).with_context(|| format!("parsing {}", p.display()))
}

/// One line of the result table.
#[derive(Debug, Clone)]
pub struct Row {
    pub figure: String,
    pub target: String,
    pub measured: String,
    pub baseline: String,
    pub ratio: String,
    /// `None`: informative line without a target.
    pub pass: Option<bool>,
}

impl Row {
    pub fn new(figure: &str, target: &str, measured: String, baseline: String) -> Self {
        Self {
            figure: figure.into(),
            target: target.into(),
            measured,
            baseline,
            ratio: String::new(),
            pass: None,
        }
    }
    pub fn ratio(mut self, r: f64) -> Self {
        self.ratio = if r.is_finite() {
            format!("{r:.1}x")
        } else {
            "-".into()
        };
        self
    }
    pub fn pass(mut self, ok: bool) -> Self {
        self.pass = Some(ok);
        self
    }
}

/// Microseconds, formatted.
pub fn us(s: f64) -> String {
    if s.is_finite() {
        format!("{:.1} us", s * 1e6)
    } else {
        "-".into()
    }
}

/// Print the rows as a markdown table, after one line per binary under test that the run
/// used (its path, and whether `BENCH_NETEM_PROXY` / `BENCH_CONTROLLER` chose it).
pub fn print_table(rows: &[Row]) {
    for l in under_test_lines() {
        println!("{l}  ");
    }
    if !under_test_lines().is_empty() {
        println!();
    }
    println!("| figure | target | measured | baseline (same run) | ratio | pass |");
    println!("|---|---|---|---|---|---|");
    for r in rows {
        let p = match r.pass {
            Some(true) => "PASS",
            Some(false) => "FAIL",
            None => "info",
        };
        println!(
            "| {} | {} | {} | {} | {} | {} |",
            r.figure, r.target, r.measured, r.baseline, r.ratio, p
        );
    }
}
