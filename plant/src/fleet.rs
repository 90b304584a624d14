//! `plant --fleet N`: N independent plants in one process, the load generator for the
//! controller's scale benchmark. Each plant has its own plant id and session epoch; the
//! controller keys sessions by (address, plant id), so each is its own session. Two I/O
//! modes ([`FleetRun::sockets`]):
//!
//! * one socket per plant (the default): each plant runs the same [`crate::run_timed`]
//!   loop as a single plant, as tasks on one tokio runtime (two system calls per plant
//!   per tick);
//! * K shared sockets (`--fleet-sockets K`, [`shared`]): K threads, each serving every
//!   K-th plant over one socket with batched `recvmmsg` / `sendmmsg`.
//!
//! No CSV per plant; one aggregated [`FleetSummary`].

mod shared;

use crate::{run_timed, PlantRun, TimerMode};
use common::path::Path;
use common::plant_core::PlantConfig;
use common::stats::{summarize, Summary};
use common::ugv::UgvParams;
use proto::drops::DropCounters;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::time::Duration;

/// A fleet run.
pub struct FleetRun {
    /// Number of plants.
    pub n: usize,
    /// Configuration of plant 0; plant k gets id `plant_id + k` and epoch `epoch + k`.
    pub template: PlantConfig,
    pub robot: UgvParams,
    pub path: Path,
    pub controller: SocketAddr,
    /// Address each plant's socket binds (port 0).
    pub bind_ip: IpAddr,
    pub timer: TimerMode,
    /// Delay between starting consecutive plants (spreads their ticks over the period).
    pub stagger: Duration,
    /// `None`: one socket per plant (tokio tasks). `Some(k)`: `k` shared sockets, one
    /// worker thread each, batched I/O (`timer` is then not used: workers wait in `ppoll`).
    pub sockets: Option<usize>,
    /// Warm each worker thread's UDP path before a sending tick (one-socket-per-plant mode;
    /// see [`crate::PlantRun::warm_up`]).
    pub warm_up: bool,
}

/// One plant of the fleet.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FleetPlant {
    pub id: u32,
    pub local_port: u16,
    pub samples: u64,
    pub commands_applied: u64,
    pub resends: u64,
    pub reached_goal: bool,
    /// The RTTs this plant measured, in order (s).
    pub rtts: Vec<f64>,
}

/// The fleet's aggregated summary (`plant --fleet N --summary-json FILE`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct FleetSummary {
    pub plants: usize,
    pub reached_goal: usize,
    pub samples: u64,
    pub commands_applied: u64,
    pub resends: u64,
    pub watchdog_stops: u64,
    pub dropped: u64,
    pub drops: DropCounters,
    pub rtt: Summary,
    pub tick_late_p99_s: f64,
    pub cmd_latency_p99_s: f64,
    /// Sample instant to sensor packet handed to the kernel (see [`crate::PlantTiming`]).
    pub sample_to_send_p50_s: f64,
    pub sample_to_send_p99_s: f64,
    pub wall_s: f64,
    pub cpu_s: f64,
    /// Sockets used (N in the one-socket-per-plant mode).
    pub sockets: usize,
    /// Sensor packets the kernel refused (shared-socket mode).
    pub send_errors: u64,
    pub per_plant: Vec<FleetPlant>,
}

/// One plant's outcome: fleet index, local port, summary, timing.
type Outcome = (
    usize,
    u16,
    common::plant_core::PlantSummary,
    crate::PlantTiming,
);

/// Run the fleet until every plant finished or `shutdown` resolves (then all stop, robots
/// stopped).
pub async fn run_fleet(
    f: FleetRun,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<FleetSummary> {
    let wall = std::time::Instant::now();
    let cpu0 = crate::process_cpu_s();
    let (outcomes, extra, send_errors, sockets) = match f.sockets {
        Some(k) => run_shared(&f, k, shutdown).await?,
        None => (
            run_per_plant(&f, shutdown).await?,
            DropCounters::new(),
            0,
            f.n,
        ),
    };
    let mut s = aggregate(&f, outcomes, extra);
    s.sockets = sockets;
    s.send_errors = send_errors;
    s.wall_s = wall.elapsed().as_secs_f64();
    s.cpu_s = crate::process_cpu_s() - cpu0;
    Ok(s)
}

/// The shared-socket mode: `k` worker threads (see [`shared`]).
async fn run_shared(
    f: &FleetRun,
    k: usize,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<(Vec<Outcome>, DropCounters, u64, usize)> {
    let k = k.clamp(1, f.n.max(1));
    let start = std::time::Instant::now();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut handles = Vec::with_capacity(k);
    let mut ports = Vec::with_capacity(k);
    for w in 0..k {
        let socket = std::net::UdpSocket::bind(SocketAddr::new(f.bind_ip, 0))?;
        ports.push(socket.local_addr()?.port());
        let plants = (w..f.n)
            .step_by(k)
            .map(|i| (i, plant_config(&f.template, i)))
            .collect();
        let plan = shared::WorkerPlan {
            plants,
            robot: f.robot.clone(),
            path: f.path.clone(),
            controller: f.controller,
            socket,
            base_id: f.template.plant_id,
            workers: k,
            worker: w,
            stagger: f.stagger.as_secs_f64(),
            start,
        };
        let stop = stop.clone();
        handles.push(
            std::thread::Builder::new()
                .name(format!("fleet-{w}"))
                .spawn(move || shared::run_worker(plan, stop))?,
        );
    }
    let join = tokio::task::spawn_blocking(move || {
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .map_err(|_| anyhow::anyhow!("a fleet worker panicked"))?
            })
            .collect::<anyhow::Result<Vec<_>>>()
    });
    tokio::pin!(join);
    tokio::pin!(shutdown);
    let results = tokio::select! {
        r = &mut join => r,
        _ = &mut shutdown => {
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            join.await
        }
    }??;
    let mut outcomes = Vec::with_capacity(f.n);
    let mut drops = DropCounters::new();
    let mut send_errors = 0;
    for (w, r) in results.into_iter().enumerate() {
        drops.add(&r.drops);
        send_errors += r.send_errors;
        for (i, sum, timing) in r.plants {
            outcomes.push((i, ports[w], sum, timing));
        }
    }
    Ok((outcomes, drops, send_errors, k))
}

/// Configuration of fleet plant `k`: id `plant_id + k`, epoch `epoch + k`.
fn plant_config(template: &PlantConfig, k: usize) -> PlantConfig {
    PlantConfig {
        plant_id: template.plant_id.wrapping_add(k as u32),
        epoch: template.epoch.wrapping_add(k as u64),
        ..template.clone()
    }
}

/// The one-socket-per-plant mode: one [`run_timed`] task per plant.
async fn run_per_plant(
    f: &FleetRun,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<Vec<Outcome>> {
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut tasks = tokio::task::JoinSet::new();
    let mut ports = Vec::with_capacity(f.n);
    for k in 0..f.n {
        let socket = tokio::net::UdpSocket::bind(SocketAddr::new(f.bind_ip, 0)).await?;
        ports.push(socket.local_addr()?.port());
        let core = plant_config(&f.template, k);
        let run = PlantRun {
            core,
            robot: f.robot.clone(),
            path: f.path.clone(),
            controller: f.controller,
            csv: None,
            progress_every: None,
            timer: f.timer,
            warm_up: f.warm_up,
            mcap: None,
        };
        let mut rx = stop_rx.clone();
        let stop = async move {
            let _ = rx.wait_for(|v| *v).await;
        };
        tasks.spawn(async move { (k, run_timed(socket, run, stop).await) });
        if !f.stagger.is_zero() {
            tokio::time::sleep(f.stagger).await;
        }
    }
    let collect = async {
        let mut out = Vec::with_capacity(f.n);
        while let Some(j) = tasks.join_next().await {
            out.push(j);
        }
        out
    };
    tokio::pin!(collect);
    tokio::pin!(shutdown);
    let results = tokio::select! {
        r = &mut collect => r,
        _ = &mut shutdown => {
            let _ = stop_tx.send(true);
            collect.await
        }
    };
    let mut out = Vec::with_capacity(f.n);
    for j in results {
        let (k, r) = j?;
        let (sum, timing) = r?;
        out.push((k, ports[k], sum, timing));
    }
    Ok(out)
}

/// The fleet's summary from every plant's outcome (`extra`: drops not owned by a plant).
fn aggregate(f: &FleetRun, outcomes: Vec<Outcome>, extra: DropCounters) -> FleetSummary {
    let mut per_plant = Vec::with_capacity(f.n);
    let (mut late, mut lat, mut rtts) = (Vec::new(), Vec::new(), Vec::new());
    let mut to_send = Vec::new();
    let mut drops = extra;
    let mut s = FleetSummary {
        plants: f.n,
        reached_goal: 0,
        samples: 0,
        commands_applied: 0,
        resends: 0,
        watchdog_stops: 0,
        dropped: 0,
        drops: DropCounters::new(),
        rtt: Summary::default(),
        tick_late_p99_s: 0.0,
        cmd_latency_p99_s: 0.0,
        sample_to_send_p50_s: 0.0,
        sample_to_send_p99_s: 0.0,
        wall_s: 0.0,
        cpu_s: 0.0,
        sockets: 0,
        send_errors: 0,
        per_plant: Vec::new(),
    };
    for (k, port, sum, timing) in outcomes {
        s.reached_goal += sum.reached_goal as usize;
        s.samples += sum.samples;
        s.commands_applied += sum.commands_applied;
        s.resends += sum.resends;
        s.watchdog_stops += sum.watchdog_stops;
        drops.add(&sum.drops);
        late.extend_from_slice(&timing.tick_late);
        lat.extend_from_slice(&timing.cmd_latency);
        to_send.extend_from_slice(&timing.sample_to_send);
        rtts.extend_from_slice(&timing.rtts);
        per_plant.push(FleetPlant {
            id: f.template.plant_id.wrapping_add(k as u32),
            local_port: port,
            samples: sum.samples,
            commands_applied: sum.commands_applied,
            resends: sum.resends,
            reached_goal: sum.reached_goal,
            rtts: timing.rtts,
        });
    }
    per_plant.sort_by_key(|p| p.id);
    s.dropped = drops.total();
    s.drops = drops;
    s.rtt = summarize(&rtts);
    s.tick_late_p99_s = summarize(&late).p99;
    s.cmd_latency_p99_s = summarize(&lat).p99;
    let ts = summarize(&to_send);
    s.sample_to_send_p50_s = ts.p50;
    s.sample_to_send_p99_s = ts.p99;
    s.per_plant = per_plant;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three plants, one socket and one plant id each, all sending to one (silent) peer.
    #[test]
    fn each_plant_has_its_own_socket_and_id() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let peer = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            let run = FleetRun {
                n: 3,
                template: PlantConfig {
                    plant_id: 5,
                    max_time: 0.05,
                    ..PlantConfig::default()
                },
                robot: UgvParams::ana2(),
                path: Path::builtin("turn90").unwrap(),
                controller: peer.local_addr().unwrap(),
                bind_ip: "127.0.0.1".parse().unwrap(),
                timer: TimerMode::Tokio,
                warm_up: true,
                stagger: Duration::ZERO,
                sockets: None,
            };
            let s = run_fleet(run, std::future::pending()).await.unwrap();
            assert_eq!(s.plants, 3);
            assert_eq!(
                s.per_plant.iter().map(|p| p.id).collect::<Vec<_>>(),
                [5, 6, 7]
            );
            let ports: std::collections::BTreeSet<u16> =
                s.per_plant.iter().map(|p| p.local_port).collect();
            assert_eq!(ports.len(), 3);
            assert!(s
                .per_plant
                .iter()
                .all(|p| p.samples >= 1 && p.rtts.is_empty()));
            let mut from = std::collections::BTreeSet::new();
            let mut buf = [0u8; 2048];
            while let Ok(Ok((n, a))) =
                tokio::time::timeout(Duration::from_millis(100), peer.recv_from(&mut buf)).await
            {
                if let Ok(proto::wire::Packet::Sensor(p)) = proto::wire::decode(&buf[..n]) {
                    from.insert((a.port(), p.header.plant_id));
                }
            }
            assert_eq!(from.len(), 3, "{from:?}");
        });
    }

    /// A peer that answers every sensor packet at once with `v = 0.1`, until 300 ms pass
    /// without one; the answer to plant `stranger_for`'s second sample is also sent from
    /// another address. Returns its address and the (port, plant id) pairs it heard.
    fn echo_peer(
        stranger_for: Option<u32>,
    ) -> (
        SocketAddr,
        std::thread::JoinHandle<std::collections::BTreeSet<(u16, u32)>>,
    ) {
        use proto::geom::Command;
        use proto::wire::{decode, encode, ControlPacket, Header, Packet};
        let peer = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        peer.set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        let addr = peer.local_addr().unwrap();
        let echo = std::thread::spawn(move || {
            let mut seen = std::collections::BTreeSet::new();
            let mut buf = [0u8; 2048];
            let stranger = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            while let Ok((n, from)) = peer.recv_from(&mut buf) {
                let Ok(Packet::Sensor(s)) = decode(&buf[..n]) else {
                    continue;
                };
                seen.insert((from.port(), s.header.plant_id));
                let reply = Packet::Control(ControlPacket {
                    header: Header {
                        plant_id: s.header.plant_id,
                        epoch: s.header.epoch,
                        seq: s.sample_seq,
                        send_time_ns: 0,
                    },
                    echo_sample_seq: s.sample_seq,
                    echo_sample_time_ns: s.sample_time_ns,
                    cmd: Command::new(0.1, 0.0),
                    ctrl_recv_ns: 0,
                    ctrl_send_ns: 0,
                    flags: 0,
                });
                let mut out = Vec::new();
                encode(&reply, &mut out);
                peer.send_to(&out, from).unwrap();
                if s.sample_seq == 2 && Some(s.header.plant_id) == stranger_for {
                    stranger.send_to(&out, from).unwrap();
                }
            }
            seen
        });
        (addr, echo)
    }

    /// Every applied command's RTT is in the plant's timing record, in order.
    fn assert_rtts_recorded(p: &FleetPlant) {
        assert_eq!(p.rtts.len() as u64, p.commands_applied, "{p:?}");
        assert!(p.rtts.iter().all(|&r| (0.0..1.0).contains(&r)), "{p:?}");
    }

    /// Two plants, one socket each, against the echoing peer: commands are applied and
    /// every RTT is recorded.
    #[test]
    fn each_plant_records_every_rtt() {
        let (addr, echo) = echo_peer(None);
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let s = rt.block_on(async {
            let run = FleetRun {
                n: 2,
                template: PlantConfig {
                    plant_id: 20,
                    max_time: 0.2,
                    ..PlantConfig::default()
                },
                robot: UgvParams::ana2(),
                path: Path::builtin("ispace").unwrap(),
                controller: addr,
                bind_ip: "127.0.0.1".parse().unwrap(),
                timer: TimerMode::Tokio,
                warm_up: false,
                stagger: Duration::ZERO,
                sockets: None,
            };
            run_fleet(run, std::future::pending()).await.unwrap()
        });
        assert_eq!(echo.join().unwrap().len(), 2);
        for p in &s.per_plant {
            assert!(p.commands_applied >= 1, "{p:?}");
            assert_rtts_recorded(p);
        }
    }

    /// Seven plants over two shared sockets against an echoing peer that answers every
    /// sensor packet at once: every plant keeps its own id and session, the two sockets
    /// carry plants 0, 2, 4, 6 and 1, 3, 5, commands are applied (stop-and-wait: never
    /// more samples than ticks) and their RTTs recorded, and a datagram from elsewhere
    /// counts as `wrong_source`.
    #[test]
    fn shared_sockets_carry_every_plant_and_its_commands() {
        let (addr, echo) = echo_peer(Some(10));
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let s = rt.block_on(async {
            let run = FleetRun {
                n: 7,
                template: PlantConfig {
                    plant_id: 10,
                    max_time: 0.3,
                    ..PlantConfig::default()
                },
                robot: UgvParams::ana2(),
                path: Path::builtin("ispace").unwrap(),
                controller: addr,
                bind_ip: "127.0.0.1".parse().unwrap(),
                timer: TimerMode::Tokio,
                warm_up: true,
                stagger: Duration::from_micros(500),
                sockets: Some(2),
            };
            run_fleet(run, std::future::pending()).await.unwrap()
        });
        let seen = echo.join().unwrap();
        assert_eq!(s.sockets, 2);
        assert_eq!(
            s.per_plant.iter().map(|p| p.id).collect::<Vec<_>>(),
            (10..17).collect::<Vec<_>>()
        );
        let ports: Vec<u16> = s.per_plant.iter().map(|p| p.local_port).collect();
        assert!(ports[0] != ports[1]);
        for (k, p) in ports.iter().enumerate() {
            assert_eq!(*p, ports[k % 2], "plant {k}");
        }
        assert_eq!(seen.len(), 7, "{seen:?}");
        for p in &s.per_plant {
            // 0.3 s at T = 10 ms: 31 ticks at most, answered at once, so most become
            // samples; a host stall skips ticks (16 of 31 was seen in CI), hence the floor.
            assert!(p.samples >= 8 && p.samples <= 31, "{p:?}");
            assert!(p.commands_applied + 1 >= p.samples, "{p:?}");
            // Answered at once, so no resend is due; a resend needs an answer later than
            // the 50 ms RTO floor, i.e. a host stall that long (this VM's reach 27-55 ms
            // now and then): at most one in a 0.3 s run. An unanswered plant would resend
            // every 50 ms or more often (5 or more here).
            assert!(p.resends <= 1, "{p:?}");
            assert_rtts_recorded(p);
        }
        let resends: u64 = s.per_plant.iter().map(|p| p.resends).sum();
        eprintln!("fleet of 7, 0.3 s: {resends} resends");
        assert_eq!(s.drops.get("wrong_source"), 1, "{:?}", s.drops);
    }
}
