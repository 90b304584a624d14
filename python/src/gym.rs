//! The Rust half of `ispace.gym.PathTrackingEnv`: the plant, the network and the
//! controller's protocol (`common::sim::step_observed`, the same cores as `ispace sim`)
//! stepped `dt` of virtual time at a time, the agent's action as the controller's command.
//!
//! The agent sits where the middleware and the tracker sit: every sample that reaches the
//! controller is answered with the latest action, which then travels the scenario's
//! downlink delay and impairments to the plant. The observation is what the controller
//! knows: the newest sample that has arrived and its age, the commands still in flight,
//! and the path ahead of the sampled pose.

use crate::run::{resolve, val_err};
use crate::scenario::PyScenario;
use common::controller_core::ControllerCore;
use common::gsm::GsmConfig;
use common::middleware::{CustomMiddleware, Middleware, MiddlewareSpec, Sample};
use common::path::Path;
use common::plant_core::{PlantCore, TrajectoryRow};
use common::proxy_core::{ProxyCore, ProxyCoreConfig};
use common::rtt::{Dir, RttPairing};
use common::scenario::{MiddlewareKind, Resolved, Weights};
use common::tracker::TrackerOutput;
use proto::geom::{Command, Pose};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

/// Commands in flight the observation shows (the newest), and path points ahead.
pub const IN_FLIGHT: usize = 4;
pub const PREVIEW: usize = 5;
/// Observation length: sample (x, y, cos phi, sin phi, v, omega, age), the commands in
/// flight (v, omega, time since sent) and the preview points (x, y in the robot's frame).
pub const OBS_LEN: usize = 7 + 3 * IN_FLIGHT + 2 * PREVIEW;
/// Commands remembered in flight at most (a lost one is forgotten after [`FORGET`] s).
const KEPT: usize = 64;
const FORGET: f64 = 2.0;

/// What the agent's middleware and the observer share.
#[derive(Default)]
struct Shared {
    action: Command,
    newest: Option<Sample>,
}

/// The agent as the controller's middleware: the sample's pose to the (unused) tracker,
/// the action as the command.
struct Agent(Arc<Mutex<Shared>>);

impl Middleware for Agent {
    fn handle_rtt(&mut self, _rtt: f64) {}
    fn handle_sample(&mut self, _now: f64, sample: &Sample) {
        if let Ok(mut s) = self.0.lock() {
            s.newest = Some(*sample);
        }
    }
    fn poll_pose(&self) -> Pose {
        self.0
            .lock()
            .ok()
            .and_then(|s| s.newest.map(|n| n.pose))
            .unwrap_or_default()
    }
    fn handle_tracker(&mut self, _out: &TrackerOutput) {}
    fn poll_command(&mut self) -> Command {
        let a = self.0.lock().map(|s| s.action).unwrap_or(Command::STOP);
        common::middleware::finite_or_stop(a)
    }
    fn tau_hat(&self) -> f64 {
        0.0
    }
}

/// The rows' cost and the commands in flight.
struct Watch {
    shared: Arc<Mutex<Shared>>,
    /// Send instant, command, datagram.
    flight: VecDeque<(f64, Command, Vec<u8>)>,
    /// Sum of (distance + penalty) * period over the rows of the step.
    cost: f64,
    penalty: f64,
    period: f64,
    distance: f64,
}

impl common::sim::LoopObserver for Watch {
    fn row(&mut self, _plant: &PlantCore, row: &TrajectoryRow) {
        self.cost += (row.dist + self.penalty) * self.period;
        self.distance = row.dist;
    }
    fn sent(&mut self, now: f64, dir: Dir, bytes: &[u8]) {
        if dir != Dir::Down {
            return;
        }
        while self
            .flight
            .front()
            .is_some_and(|f| now - f.0 > FORGET || self.flight.len() >= KEPT)
        {
            self.flight.pop_front();
        }
        let a = self
            .shared
            .lock()
            .map(|s| s.action)
            .unwrap_or(Command::STOP);
        self.flight.push_back((now, a, bytes.to_vec()));
    }
    fn delivered(&mut self, _now: f64, dir: Dir, bytes: &[u8]) {
        if dir == Dir::Down {
            if let Some(i) = self.flight.iter().position(|f| f.2 == bytes) {
                self.flight.remove(i);
            }
        }
    }
}

type Net = ProxyCore<u32, RttPairing<common::proxy_core::FlowId>>;

/// One environment: the scenario and its cores for the current episode.
pub struct Env {
    base: Resolved,
    /// J's weights of the scenario's path, computed once.
    weights: Weights,
    plant: PlantCore,
    controller: ControllerCore<u32>,
    net: Net,
    watch: Watch,
    path: Arc<Path>,
    t: f64,
    dt: f64,
    spacing: f64,
}

/// What one step gave.
pub struct Step {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

impl Env {
    fn new(base: Resolved, dt: f64, penalty: f64, spacing: f64) -> PyResult<Self> {
        let shared = Arc::new(Mutex::new(Shared::default()));
        let weights = common::baseline::weights(&base);
        let (plant, controller, net) = cores(&base, &weights, &shared)?;
        Ok(Self {
            weights,
            path: base.path.clone(),
            watch: Watch {
                shared,
                flight: VecDeque::new(),
                cost: 0.0,
                penalty,
                period: base.scenario.plant.period,
                distance: 0.0,
            },
            base,
            plant,
            controller,
            net,
            t: 0.0,
            dt,
            spacing,
        })
    }

    /// A new episode with the delay law and impairments seeded by `seed`.
    fn reset(&mut self, seed: u64) -> PyResult<()> {
        self.base.scenario.seed = seed;
        let shared = Arc::new(Mutex::new(Shared::default()));
        let (plant, controller, net) = cores(&self.base, &self.weights, &shared)?;
        (self.plant, self.controller, self.net) = (plant, controller, net);
        self.watch.shared = shared;
        self.watch.flight.clear();
        self.watch.cost = 0.0;
        self.t = 0.0;
        Ok(())
    }

    fn step(&mut self, action: Command) -> Step {
        if let Ok(mut s) = self.watch.shared.lock() {
            s.action = action;
        }
        let end = self.t + self.dt;
        self.watch.cost = 0.0;
        loop {
            let next = match (self.plant.poll_timeout(), self.net.poll_timeout()) {
                (Some(a), Some(b)) => a.min(b),
                (Some(a), None) => a,
                _ => break,
            };
            if next > end + 1e-12 {
                break;
            }
            let stepped = common::sim::step_observed(
                &mut self.plant,
                &mut self.controller,
                &mut self.net,
                &mut self.watch,
            );
            if stepped.is_none() {
                break;
            }
        }
        self.t = end;
        let f = self.plant.finished();
        Step {
            reward: -self.watch.cost,
            terminated: f.is_some_and(|f| f.reached_goal),
            truncated: f.is_some_and(|f| !f.reached_goal),
        }
    }

    fn observe(&self, out: &mut [f32]) {
        let (newest, _) = self
            .watch
            .shared
            .lock()
            .map(|s| (s.newest, s.action))
            .unwrap_or((None, Command::STOP));
        let (pose, vel, age) = match newest {
            Some(s) => (s.pose, s.measured, self.t - s.t),
            None => (self.path.start_pose(), Command::STOP, self.t),
        };
        let (c, s) = (pose.phi.cos(), pose.phi.sin());
        let mut o = [0f32; OBS_LEN];
        o[..7].copy_from_slice(&[
            pose.x as f32,
            pose.y as f32,
            c as f32,
            s as f32,
            vel.v as f32,
            vel.omega as f32,
            age as f32,
        ]);
        for (i, f) in self.watch.flight.iter().rev().take(IN_FLIGHT).enumerate() {
            let k = 7 + 3 * i;
            o[k..k + 3].copy_from_slice(&[f.1.v as f32, f.1.omega as f32, (self.t - f.0) as f32]);
        }
        let d0 = self.path.nearest(pose.x, pose.y).d;
        for i in 0..PREVIEW {
            let [px, py] = self.path.point(d0 + self.spacing * (i + 1) as f64);
            let (dx, dy) = (px - pose.x, py - pose.y);
            let k = 7 + 3 * IN_FLIGHT + 2 * i;
            o[k] = (c * dx + s * dy) as f32;
            o[k + 1] = (-s * dx + c * dy) as f32;
        }
        out.copy_from_slice(&o);
    }
}

/// The cores of one episode of `r`, the agent `shared` as the middleware.
fn cores(
    r: &Resolved,
    weights: &Weights,
    shared: &Arc<Mutex<Shared>>,
) -> PyResult<(PlantCore, ControllerCore<u32>, Net)> {
    let net = r.network_config();
    let model = net.rtt_model().map_err(val_err)?;
    let plant = PlantCore::new(r.plant_config(weights), r.robot.clone(), (*r.path).clone());
    let mut cfg = r.controller_config();
    let agent = shared.clone();
    cfg.middleware.custom = Some(CustomMiddleware {
        name: "agent".into(),
        plant_mode: common::plant_core::PlantMode::Apply,
        build: Arc::new(
            move |_: &MiddlewareSpec, _: &GsmConfig, _: &Arc<Path>| -> Box<dyn Middleware> {
                Box::new(Agent(agent.clone()))
            },
        ),
    });
    let mut controller = ControllerCore::new(cfg);
    if let Some(k) = r.key.clone() {
        controller.set_key(k);
    }
    let core = ProxyCoreConfig {
        queue: net.queue,
        ..ProxyCoreConfig::default()
    };
    let pairing = RttPairing::new(model, net.split);
    Ok((
        plant,
        controller,
        ProxyCore::new(core, net.impairments(), pairing),
    ))
}

fn le_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// `n` environments of one scenario, stepped together (`ispace.gym`'s single and vector
/// forms): actions in, observations, rewards and end flags out as little-endian bytes.
#[pyclass(name = "EnvCore", module = "ispace._ispace", unsendable)]
pub struct PyEnvCore {
    envs: Vec<Env>,
    /// Next-step autoreset (gymnasium.vector's default): the env ended last step.
    ended: Vec<bool>,
    seeds: Vec<u64>,
    obs: Vec<f32>,
    /// Threads a step runs on (1: the calling thread).
    threads: usize,
}

#[pymethods]
impl PyEnvCore {
    /// `n` environments of `scenario` (any middleware it names is replaced by the agent),
    /// each step `dt` s of virtual time (default: the sampling period), the reward
    /// `-(distance + time_penalty) * period` summed over the step's plant ticks, the path
    /// preview `spacing` m apart.
    #[new]
    #[pyo3(signature = (scenario, n = 1, dt = None, time_penalty = 0.1, spacing = 0.1, threads = 1))]
    fn new(
        scenario: PyRef<'_, PyScenario>,
        n: usize,
        dt: Option<f64>,
        time_penalty: f64,
        spacing: f64,
        threads: usize,
    ) -> PyResult<Self> {
        let mut s = scenario.scenario.clone();
        s.controller.middleware = MiddlewareKind::NONE;
        let dt = dt.unwrap_or(s.plant.period);
        if !(dt.is_finite() && dt > 0.0) {
            return Err(val_err(format!(
                "dt {dt}: must be a positive number of seconds"
            )));
        }
        let r = resolve(s)?;
        let seed = r.scenario.seed;
        let envs = (0..n.max(1))
            .map(|_| Env::new(r.clone(), dt, time_penalty, spacing))
            .collect::<PyResult<Vec<_>>>()?;
        let n = envs.len();
        Ok(Self {
            envs,
            ended: vec![false; n],
            seeds: (0..n as u64).map(|k| seed + k).collect(),
            obs: vec![0.0; n * OBS_LEN],
            threads: threads.max(1),
        })
    }

    #[classattr]
    fn obs_len() -> usize {
        OBS_LEN
    }

    /// Reset every environment (`seed`: env k gets `seed + k`), their observations back.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyBytes>> {
        for k in 0..self.envs.len() {
            if let Some(s) = seed {
                self.seeds[k] = s + k as u64;
            }
            self.envs[k].reset(self.seeds[k])?;
            self.ended[k] = false;
            self.envs[k].observe(&mut self.obs[k * OBS_LEN..(k + 1) * OBS_LEN]);
        }
        Ok(PyBytes::new(py, &le_f32(&self.obs)))
    }

    /// Reset environment `k` alone (`seed` if given).
    #[pyo3(signature = (k, seed = None))]
    fn reset_one<'py>(
        &mut self,
        py: Python<'py>,
        k: usize,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        if k >= self.envs.len() {
            return Err(val_err(format!("env {k} of {}", self.envs.len())));
        }
        if let Some(s) = seed {
            self.seeds[k] = s;
        }
        self.envs[k].reset(self.seeds[k])?;
        self.ended[k] = false;
        let o = &mut self.obs[k * OBS_LEN..(k + 1) * OBS_LEN];
        self.envs[k].observe(o);
        Ok(PyBytes::new(py, &le_f32(o)))
    }

    /// One step of every environment with `actions` (n x 2 little-endian f64: v, omega);
    /// an environment that ended at the last step is reset first (next-step autoreset:
    /// reward 0, not ended). Returns observations (n x obs_len f32), rewards (f64),
    /// terminated and truncated (u8), as bytes. The interpreter is released; with
    /// `threads` > 1 the environments are split among that many threads.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
    ) -> PyResult<(
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    )> {
        let n = self.envs.len();
        let acts = parse_actions(actions, n)?;
        let threads = self.threads.min(n);
        let (envs, ended, seeds, obs) = (
            &mut self.envs,
            &mut self.ended,
            &mut self.seeds,
            &mut self.obs,
        );
        let out = py.detach(|| step_all(envs, ended, seeds, obs, &acts, threads))?;
        let rb: Vec<u8> = out.iter().flat_map(|x| x.0.to_le_bytes()).collect();
        let term: Vec<u8> = out.iter().map(|x| x.1).collect();
        let trunc: Vec<u8> = out.iter().map(|x| x.2).collect();
        Ok((
            PyBytes::new(py, &le_f32(&self.obs)),
            PyBytes::new(py, &rb),
            PyBytes::new(py, &term),
            PyBytes::new(py, &trunc),
        ))
    }

    /// One step of environment 0 with `(v, omega)` (no autoreset): its observation (f32
    /// bytes), reward, terminated, truncated, distance to the path (m) and time (s).
    #[allow(clippy::type_complexity)]
    fn step_one<'py>(
        &mut self,
        py: Python<'py>,
        v: f64,
        omega: f64,
    ) -> (Bound<'py, PyBytes>, f64, bool, bool, f64, f64) {
        let env = &mut self.envs[0];
        let s = env.step(Command::new(v, omega));
        let o = &mut self.obs[..OBS_LEN];
        env.observe(o);
        (
            PyBytes::new(py, &le_f32(o)),
            s.reward,
            s.terminated,
            s.truncated,
            env.watch.distance,
            env.t,
        )
    }

    /// The distance to the path (m) at each environment's last plant tick.
    fn distances(&self) -> Vec<f64> {
        self.envs.iter().map(|e| e.watch.distance).collect()
    }

    /// Virtual time of each environment (s).
    fn times(&self) -> Vec<f64> {
        self.envs.iter().map(|e| e.t).collect()
    }
}

/// `actions` as `n` commands (2 little-endian f64 each: v, omega).
fn parse_actions(actions: &[u8], n: usize) -> PyResult<Vec<Command>> {
    if actions.len() != n * 16 {
        return Err(val_err(format!(
            "actions: {} bytes for {n} environments of 2 f64 each",
            actions.len()
        )));
    }
    Ok(actions
        .chunks_exact(16)
        .map(|c| {
            let f = |b: &[u8]| f64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
            Command::new(f(&c[..8]), f(&c[8..]))
        })
        .collect())
}

/// One environment's step with `act`, its observation written to `o`; one that `ended`
/// at the last step is reset instead with its seed advanced by `n` (reward 0, not ended).
/// Its reward, terminated and truncated.
fn advance(
    env: &mut Env,
    ended: &mut bool,
    seed: &mut u64,
    o: &mut [f32],
    act: Command,
    n: usize,
) -> PyResult<(f64, u8, u8)> {
    if *ended {
        *seed += n as u64;
        env.reset(*seed)?;
        *ended = false;
        env.observe(o);
        return Ok((0.0, 0, 0));
    }
    let s = env.step(act);
    *ended = s.terminated || s.truncated;
    env.observe(o);
    Ok((s.reward, u8::from(s.terminated), u8::from(s.truncated)))
}

/// [`advance`] for every environment, on the calling thread or split among `threads`.
fn step_all(
    envs: &mut [Env],
    ended: &mut [bool],
    seeds: &mut [u64],
    obs: &mut [f32],
    acts: &[Command],
    threads: usize,
) -> PyResult<Vec<(f64, u8, u8)>> {
    let n = envs.len();
    let mut out = vec![(0.0, 0u8, 0u8); n];
    if threads < 2 {
        advance_chunk((envs, ended, seeds, obs, &mut out), acts, n)?;
        return Ok(out);
    }
    let chunk = n.div_ceil(threads);
    let results: Vec<PyResult<()>> = std::thread::scope(|sc| {
        let hs: Vec<_> = envs
            .chunks_mut(chunk)
            .zip(ended.chunks_mut(chunk))
            .zip(seeds.chunks_mut(chunk))
            .zip(obs.chunks_mut(chunk * OBS_LEN))
            .zip(out.chunks_mut(chunk))
            .enumerate()
            .map(|(ci, ((((e, d), s), o), r))| {
                let acts = &acts[ci * chunk..];
                sc.spawn(move || advance_chunk((e, d, s, o, r), acts, n))
            })
            .collect();
        hs.into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(val_err("an environment panicked")))
            })
            .collect()
    });
    for r in results {
        r?;
    }
    Ok(out)
}

/// One run of consecutive environments, their flags, seeds, observations and results:
/// [`advance`] each with its action (`acts` starts at the run's first), `n` in all.
type Chunk<'a> = (
    &'a mut [Env],
    &'a mut [bool],
    &'a mut [u64],
    &'a mut [f32],
    &'a mut [(f64, u8, u8)],
);

fn advance_chunk((e, d, s, o, r): Chunk<'_>, acts: &[Command], n: usize) -> PyResult<()> {
    for i in 0..e.len() {
        r[i] = advance(
            &mut e[i],
            &mut d[i],
            &mut s[i],
            &mut o[i * OBS_LEN..(i + 1) * OBS_LEN],
            acts[i],
            n,
        )?;
    }
    Ok(())
}
