//! The edge of the proxy: [`prepare`] validates the configuration and builds the RTT
//! model; [`run_prepared`] hands the listening socket to the datapath thread
//! ([`crate::datapath`], which does all the forwarding), waits for `shutdown` (a future,
//! so tests and `ispace run` drive it from tokio), rings the thread's doorbell and returns
//! its report.

use std::future::Future;

use common::rtt::{RttModel, RttPairing};
use tokio::net::UdpSocket;

use crate::config::{ProxyConfig, ProxyError};
use crate::datapath::Datapath;
use crate::record::Recorder;
use crate::report::ProxyReport;
use shell::sched;

/// A validated configuration with its RTT model built and record file open.
pub struct Prepared {
    config: ProxyConfig,
    pairing: RttPairing<u64>,
    recorder: Option<Recorder>,
    label: String,
}

impl Prepared {
    /// The RTT model label (for logs).
    pub fn label(&self) -> &str {
        &self.label
    }
}

/// Validate `config`, build the RTT model (from `network.rtt_text` for file specs) and
/// create the record file. Every failure is a [`ProxyError::Config`] naming the problem.
pub fn prepare(config: ProxyConfig) -> Result<Prepared, ProxyError> {
    config.validate()?;
    let net = &config.network;
    let model = RttModel::new(&net.rtt, net.rtt_text.as_deref(), net.seed, net.extra_delay)
        .map_err(|e| match net.rtt.file() {
            Some(f) => ProxyError::Config(format!("rtt file '{f}': {e}")),
            None => ProxyError::Config(e.to_string()),
        })?;
    let label = model.label();
    let recorder = config.record.as_deref().map(Recorder::create).transpose()?;
    Ok(Prepared {
        pairing: RttPairing::new(model, config.network.split),
        config,
        recorder,
        label,
    })
}

/// Run the proxy on `socket` until `shutdown` completes; see [`prepare`] and
/// [`run_prepared`].
pub async fn run(
    socket: UdpSocket,
    config: ProxyConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<ProxyReport, ProxyError> {
    run_prepared(socket, prepare(config)?, shutdown).await
}

fn io_err(what: &str) -> impl FnOnce(std::io::Error) -> ProxyError + '_ {
    move |e| ProxyError::Io(format!("{what}: {e}"))
}

/// Run a [`Prepared`] proxy on `socket` (the listening socket, already bound) until
/// `shutdown` completes. Datagrams still queued at shutdown are dropped as `shutdown`.
/// The forwarding runs on its own OS thread (`netem-datapath`, `SCHED_FIFO` if
/// `config.realtime` and permitted); this future only waits.
pub async fn run_prepared(
    socket: UdpSocket,
    prepared: Prepared,
    shutdown: impl Future<Output = ()>,
) -> Result<ProxyReport, ProxyError> {
    let Prepared {
        config: cfg,
        pairing,
        recorder,
        label,
    } = prepared;
    let listen_addr = socket.local_addr().map_err(io_err("listening socket"))?;
    let std_listen = socket.into_std().map_err(io_err("listening socket"))?;
    let realtime = cfg.realtime;
    let (dp, bell) =
        Datapath::new(&cfg, pairing, recorder, std_listen).map_err(io_err("datapath setup"))?;
    let (tx, mut rx) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name("netem-datapath".into())
        .spawn(move || {
            sched::tight_timer_slack();
            let rt = realtime && sched::try_set_realtime(sched::PROXY_PRIORITY);
            if realtime && !rt {
                tracing::info!("datapath thread: SCHED_FIFO refused; running at normal priority");
            }
            let _ = tx.send(
                dp.run(rt)
                    .map(|done| ProxyReport::new(&cfg, label, listen_addr, rt, done)),
            );
        })
        .map_err(io_err("datapath thread"))?;
    tokio::pin!(shutdown);
    let done = tokio::select! {
        _ = &mut shutdown => {
            bell.ring();
            (&mut rx).await
        }
        r = &mut rx => r,
    };
    match done {
        Ok(Ok(report)) => Ok(report),
        Ok(Err(e)) => Err(ProxyError::Io(format!("datapath: {e}"))),
        Err(_) => Err(ProxyError::Io("datapath thread failed".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::rtt::{DropReason, RttSpec};
    use std::net::SocketAddr;
    use std::time::{Duration, Instant};
    use tokio::sync::oneshot;

    async fn echo_server() -> (SocketAddr, tokio::task::JoinHandle<()>) {
        let s = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = s.local_addr().unwrap();
        let h = tokio::spawn(async move {
            let mut buf = [0u8; 70_000];
            while let Ok((n, from)) = s.recv_from(&mut buf).await {
                let _ = s.send_to(&buf[..n], from).await;
            }
        });
        (addr, h)
    }

    async fn start(
        cfg: ProxyConfig,
    ) -> (
        SocketAddr,
        oneshot::Sender<()>,
        tokio::task::JoinHandle<Result<ProxyReport, ProxyError>>,
    ) {
        let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = sock.local_addr().unwrap();
        let (tx, rx) = oneshot::channel::<()>();
        let h = tokio::spawn(run(sock, cfg, async move {
            let _ = rx.await;
        }));
        (addr, tx, h)
    }

    #[tokio::test]
    async fn const_delay_round_trip_and_counts() {
        let (echo, _e) = echo_server().await;
        let mut cfg = ProxyConfig::new(echo);
        cfg.network.rtt = RttSpec::Const(0.030);
        cfg.network.split = common::rtt::SplitPolicy::Fraction(0.5);
        let (proxy, stop, h) = start(cfg).await;
        let client = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let mut buf = [0u8; 64];
        for i in 0..5u8 {
            let t0 = Instant::now();
            client.send_to(&[i; 10], proxy).await.unwrap();
            let (n, _) = tokio::time::timeout(Duration::from_secs(2), client.recv_from(&mut buf))
                .await
                .unwrap()
                .unwrap();
            let rtt = t0.elapsed().as_secs_f64();
            assert_eq!(&buf[..n], &[i; 10]);
            // Never early; how late is the release bench's job (this VM's host stalls
            // stretch a round trip by tens of ms now and then: 56.5 ms was seen in CI).
            assert!((0.030..0.5).contains(&rtt), "rtt {rtt}");
        }
        stop.send(()).unwrap();
        let rep = h.await.unwrap().unwrap();
        assert_eq!(
            (rep.up.received, rep.up.forwarded, rep.down.forwarded),
            (5, 5, 5)
        );
        assert_eq!(rep.flows_created, 1);
        assert!((rep.applied_delay_s.up.mean - 0.015).abs() < 1e-12);
        assert!((rep.applied_delay_s.down.mean - 0.015).abs() < 1e-12);
        assert_eq!(rep.applied_delay_s.rtt.count, 5);
        assert_eq!(rep.release_error_s.count, 10);
        assert_eq!(rep.split, "fraction:0.5");
    }

    #[tokio::test]
    async fn oversize_and_flow_table_full_are_dropped_with_reasons() {
        let (echo, _e) = echo_server().await;
        let mut cfg = ProxyConfig::new(echo);
        cfg.network.rtt = RttSpec::None;
        cfg.max_flows = 1;
        cfg.max_datagram = 100;
        let (proxy, stop, h) = start(cfg).await;
        let a = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let mut buf = [0u8; 256];
        a.send_to(&[1; 100], proxy).await.unwrap();
        let (n, _) = tokio::time::timeout(Duration::from_secs(2), a.recv_from(&mut buf))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(n, 100);
        a.send_to(&[1; 101], proxy).await.unwrap();
        b.send_to(&[2; 10], proxy).await.unwrap();
        // Nothing comes back for either.
        assert!(
            tokio::time::timeout(Duration::from_millis(200), b.recv_from(&mut buf))
                .await
                .is_err()
        );
        assert!(
            tokio::time::timeout(Duration::from_millis(50), a.recv_from(&mut buf))
                .await
                .is_err()
        );
        stop.send(()).unwrap();
        let rep = h.await.unwrap().unwrap();
        assert_eq!(rep.up.received, 3);
        assert_eq!(rep.up.forwarded, 1);
        assert_eq!(rep.up.dropped.get(DropReason::Oversize), 1);
        assert_eq!(rep.up.dropped.get(DropReason::FlowTableFull), 1);
        assert_eq!(rep.flows_created, 1);
    }

    #[tokio::test]
    async fn an_idle_flow_is_evicted_for_a_new_one_and_its_socket_unwatched() {
        let (echo, _e) = echo_server().await;
        let mut cfg = ProxyConfig::new(echo);
        cfg.network.rtt = RttSpec::None;
        cfg.max_flows = 1;
        cfg.idle_timeout = Duration::from_millis(200);
        let (proxy, stop, h) = start(cfg).await;
        let mut buf = [0u8; 64];
        for (k, c) in [1u8, 2, 3].into_iter().enumerate() {
            let s = UdpSocket::bind("127.0.0.1:0").await.unwrap();
            s.send_to(&[c; 8], proxy).await.unwrap();
            let (n, _) = tokio::time::timeout(Duration::from_secs(2), s.recv_from(&mut buf))
                .await
                .unwrap()
                .unwrap();
            assert_eq!(&buf[..n], &[c; 8], "client {k}");
            // Idleness is the input here: let the flow go idle before the next client.
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
        stop.send(()).unwrap();
        let rep = h.await.unwrap().unwrap();
        assert_eq!((rep.flows_created, rep.flows_evicted), (3, 2));
        assert_eq!((rep.up.forwarded, rep.down.forwarded), (3, 3));
        assert_eq!(rep.down.dropped.total(), 0);
    }

    #[tokio::test]
    async fn queued_datagrams_are_dropped_at_shutdown_and_config_errors_are_typed() {
        let (echo, _e) = echo_server().await;
        let mut cfg = ProxyConfig::new(echo);
        cfg.network.rtt = RttSpec::Const(10.0);
        let (proxy, stop, h) = start(cfg).await;
        let a = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        a.send_to(b"x", proxy).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
        stop.send(()).unwrap();
        let rep = h.await.unwrap().unwrap();
        assert_eq!(rep.up.dropped.get(DropReason::Shutdown), 1);

        let mut bad = ProxyConfig::new(echo);
        bad.network.rtt = RttSpec::Hist("h.csv".into());
        bad.network.rtt_text = Some("0.3,0.2,1\n".into());
        let e = prepare(bad).err().unwrap();
        assert_eq!(
            e.to_string(),
            "rtt file 'h.csv': histogram line 1: lo 0.3 must be < hi 0.2"
        );
        assert_eq!(e.exit_code(), 2);
    }
}
