//! The floor against the time between round trips: a raw UDP ping-pong with an echo
//! process, paced at gaps from 1 ms to 240 ms, once with both ends sleeping between
//! datagrams (blocking receive, sleeping pinger) and once with both ends spinning
//! (non-blocking echo and pinger, busy-waiting). It explains why figure 2 depends on how
//! often the loop's processes see traffic: the fidelity fleet's 40 plants put an event on
//! the path every ~6 ms, a single plant one round trip every ~0.24 s. The PM QoS request is
//! held throughout, as the runtime's binaries hold it.

use crate::util::{self, quantile, Row};
use std::net::UdpSocket;
use std::process::Command;
use std::time::{Duration, Instant};

/// Gaps between round trips (s).
const GAPS: [f64; 4] = [0.001, 0.006, 0.030, 0.240];

/// `bench __echo [--spin]`: echo every datagram back until 3 s pass without one, sleeping
/// in `recv` or (`spin`) polling the socket without sleeping.
pub fn echo(spin: bool) -> anyhow::Result<()> {
    let s = UdpSocket::bind("127.0.0.1:0")?;
    println!("listening on {}", s.local_addr()?);
    use std::io::Write;
    std::io::stdout().flush()?;
    s.set_nonblocking(spin)?;
    s.set_read_timeout(Some(Duration::from_secs(3)))?;
    let mut buf = [0u8; 2048];
    let mut last = Instant::now();
    while last.elapsed() < Duration::from_secs(3) {
        match s.recv_from(&mut buf) {
            Ok((n, from)) => {
                s.send_to(&buf[..n], from)?;
                last = Instant::now();
            }
            Err(_) if spin => std::hint::spin_loop(),
            Err(_) => break,
        }
    }
    Ok(())
}

/// `n` round trips through `s` (connected to an echo), each after `gap` spent sleeping or
/// (`spin`) busy-waiting; the RTTs (s) of those answered within 1 s. With `spin` the
/// socket must be non-blocking.
pub fn round_trips(
    s: &UdpSocket,
    gap: Duration,
    n: usize,
    spin: bool,
) -> std::io::Result<Vec<f64>> {
    let mut buf = [0u8; 64];
    let mut rtts = Vec::with_capacity(n);
    for k in 0..n {
        let until = Instant::now() + gap;
        if spin {
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        } else {
            std::thread::sleep(until - Instant::now());
        }
        let t = Instant::now();
        s.send(&(k as u64).to_le_bytes())?;
        loop {
            match s.recv(&mut buf) {
                Ok(_) => {
                    rtts.push(t.elapsed().as_secs_f64());
                    break;
                }
                Err(_) if spin && t.elapsed() < Duration::from_secs(1) => {}
                Err(_) => break,
            }
        }
    }
    Ok(rtts)
}

/// Round-trip p50 (s) at each of [`GAPS`], `spin`ning or sleeping at both ends; `budget`
/// seconds of gaps per point (at least 3 round trips, at most 200).
fn measure(spin: bool, budget: f64) -> anyhow::Result<Vec<f64>> {
    let mut c = Command::new(std::env::current_exe()?);
    c.arg("__echo");
    if spin {
        c.arg("--spin");
    }
    let mut e = util::spawn_server(c)?;
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(e.addr)?;
    s.set_nonblocking(spin)?;
    s.set_read_timeout(Some(Duration::from_secs(1)))?;
    let mut out = Vec::with_capacity(GAPS.len());
    for gap in GAPS {
        let n = ((budget / gap) as usize).clamp(3, 200);
        let rtts = round_trips(&s, Duration::from_secs_f64(gap), n, spin)?;
        out.push(quantile(&rtts, 0.5));
    }
    let _ = e.child.kill();
    let _ = e.child.wait();
    Ok(out)
}

pub fn run(budget: f64) -> anyhow::Result<Vec<Row>> {
    let _qos = shell::pm_qos::hold_unless(false, "bench gaps");
    let gaps = GAPS
        .iter()
        .map(|g| format!("{}", g * 1e3))
        .collect::<Vec<_>>()
        .join(" / ");
    let mut rows = Vec::new();
    for (spin, how) in [(false, "both ends sleeping"), (true, "both ends spinning")] {
        let p = measure(spin, budget)?;
        let text = p
            .iter()
            .map(|x| format!("{:.1}", x * 1e6))
            .collect::<Vec<_>>()
            .join(" / ");
        rows.push(
            Row::new(
                &format!("floor against the gap between round trips ({how})"),
                "-",
                format!("ping-pong p50 {text} us at gaps of {gaps} ms"),
                format!("the 1 ms gap: {:.1} us", p[0] * 1e6),
            )
            .ratio(p[GAPS.len() - 1] / p[0]),
        );
    }
    Ok(rows)
}
