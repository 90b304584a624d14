//! Benchmark 7: recordings (docs/RECORDING.md). (a) A fleet recorded by the controller
//! (`controller --mcap`, every session's decisions and datagrams, the plant id in the
//! topic): the controller's CPU with and without recording in the same run, and every
//! message accounted for (decisions recorded = replies sent, datagram ends recorded =
//! datagrams received + replies). (b) MCAP write throughput (the `recording` crate over
//! the `mcap` crate's writer, its thread included) against a plain buffered file write of
//! the same payload bytes.

use crate::util::{self, Row};
use anyhow::bail;
use std::io::Write;
use std::process::Command;
use std::time::Instant;

/// CPU seconds (user + system) a live process has used, from `/proc/PID/stat`.
fn cpu_s(pid: u32) -> anyhow::Result<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the command name (which is in parentheses): utime is the 12th, stime the
    // 13th of those.
    let rest = s.rsplit_once(')').map(|x| x.1).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Ok((ticks(11) + ticks(12)) / hz)
}

struct Fleet {
    cpu_s: f64,
    secs: f64,
    received: u64,
    replies: u64,
    /// Decisions and datagram ends in the file (with recording).
    decisions: u64,
    events: u64,
}

fn fleet(n: usize, secs: f64, period: f64, record: bool) -> anyhow::Result<Fleet> {
    let dir = util::scratch(&format!("recording-fleet-{record}"))?;
    let rep = dir.join("controller.json");
    let mcap = dir.join("controller.mcap");
    let mut c = util::fleet_controller(n, &rep);
    if record {
        c.arg("--mcap").arg(&mcap);
    }
    let mut ctrl = util::spawn_server(c)?;
    let stagger = ((period * 1e6) as usize / n.max(1)).max(1);
    let t0 = Instant::now();
    let cpu0 = cpu_s(ctrl.child.id())?;
    let st = Command::new(util::bin("plant"))
        .args([
            "--controller",
            &ctrl.addr.to_string(),
            "--bind",
            "127.0.0.1:0",
        ])
        .args(["--fleet", &n.to_string(), "--period", &period.to_string()])
        .args([
            "--fleet-sockets",
            "1",
            "--fleet-stagger-us",
            &stagger.to_string(),
        ])
        .args(["--max-time", &secs.to_string()])
        .env("RUST_LOG", "warn")
        .status()?;
    if !st.success() {
        bail!("plant --fleet {n} failed: {st}");
    }
    let cpu = cpu_s(ctrl.child.id())? - cpu0;
    let wall = t0.elapsed().as_secs_f64();
    util::terminate(&mut ctrl.child)?;
    let r = util::read_json(&rep)?;
    let (mut decisions, mut events) = (0, 0);
    if record {
        let rec = recording::read::read(&mcap)?;
        for m in &rec.messages {
            match m.kind {
                Some((recording::Kind::Gsm, _)) => decisions += 1,
                Some((recording::Kind::PacketEvents, _)) => events += 1,
                _ => {}
            }
        }
    }
    Ok(Fleet {
        cpu_s: cpu,
        secs: wall,
        received: r["counters"]["received"].as_u64().unwrap_or(0),
        replies: r["counters"]["replies"].as_u64().unwrap_or(0),
        decisions,
        events,
    })
}

/// MCAP write throughput vs a plain file write of the same payload bytes (MB/s).
fn throughput(messages: usize) -> anyhow::Result<(f64, f64, u64)> {
    let dir = util::scratch("recording-throughput")?;
    let pose = recording::msgs::PoseStamped {
        header: recording::msgs::Header {
            stamp: recording::msgs::Time::from_ns(1),
            frame_id: "map".into(),
        },
        pose: recording::msgs::Pose::default(),
    };
    let data = recording::cdr::encode(&pose)?;
    let bytes = (data.len() * messages) as u64;
    let t = Instant::now();
    let mut rec =
        recording::Recorder::create(&dir.join("bench.mcap"), recording::TimeBase::VIRTUAL, None)?;
    for i in 0..messages {
        let kind = recording::Kind::GroundTruthPose;
        rec.raw(kind, (i % 8) as u32, i as u64, i as u64, &data)?;
    }
    rec.finish()?;
    let mcap_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut f =
        std::io::BufWriter::with_capacity(1 << 16, std::fs::File::create(dir.join("plain.bin"))?);
    for _ in 0..messages {
        f.write_all(&data)?;
    }
    f.into_inner()?.sync_data().ok();
    let plain_s = t.elapsed().as_secs_f64();
    Ok((
        bytes as f64 / mcap_s / 1e6,
        bytes as f64 / plain_s / 1e6,
        bytes,
    ))
}

pub fn run(n: usize, secs: f64, period: f64, messages: usize) -> anyhow::Result<Vec<Row>> {
    let off = fleet(n, secs, period, false)?;
    let on = fleet(n, secs, period, true)?;
    let core = |f: &Fleet| f.cpu_s / f.secs;
    let cost = core(&on) - core(&off);
    let expected_events = on.received + on.replies;
    let lossless = on.decisions == on.replies && on.events == expected_events;
    let (mcap_mb, plain_mb, bytes) = throughput(messages)?;
    Ok(vec![
        Row::new(
            &format!("7. fleet recording: controller CPU added by --mcap, N = {n}, T = {period} s"),
            "<= 5 % of one core, no message lost",
            format!(
                "{:+.1} % of a core ({:.1} % with, {:.1} % without); {} decisions recorded \
                 of {} replies, {} datagram ends of {}",
                100.0 * cost,
                100.0 * core(&on),
                100.0 * core(&off),
                on.decisions,
                on.replies,
                on.events,
                expected_events
            ),
            format!(
                "the same fleet without recording: {:.1} % of a core",
                100.0 * core(&off)
            ),
        )
        .pass(cost <= 0.05 && lossless),
        Row::new(
            "7. MCAP write throughput (PoseStamped messages, writer thread included)",
            "report",
            format!("{mcap_mb:.0} MB/s ({messages} messages, {bytes} payload bytes)"),
            format!("plain buffered write of the same bytes: {plain_mb:.0} MB/s"),
        )
        .ratio(mcap_mb / plain_mb),
    ])
}
