//! Warming the kernel's UDP path before a send that is known in advance.
//!
//! On this project's 2-vCPU guest a datagram sent after tens of milliseconds without traffic
//! costs ~40 us more per hop than one sent a millisecond after the last (`bench gaps`): the
//! host's other tenants have evicted the network code and data from the caches, and spinning
//! or system calls do not keep them (docs/PERFORMANCE.md). What does is traffic: one tiny
//! datagram through loopback to a private socket, and reading it back, pulls the send path
//! (UDP, IP, loopback, the receive softirq) and the receive path of this CPU back into the
//! caches. A sender that knows when its next datagram leaves (the proxy's releases, the
//! plant's ticks) calls [`PathWarmer::warm`] a little before, when the path has been idle.
//! The datagram never leaves this process's own socket.

use std::io;
use std::net::UdpSocket;

/// A private loopback socket connected to itself.
#[derive(Debug)]
pub struct PathWarmer {
    sock: UdpSocket,
    sent: u64,
}

impl PathWarmer {
    pub fn new() -> io::Result<Self> {
        let sock = UdpSocket::bind("127.0.0.1:0")?;
        sock.connect(sock.local_addr()?)?;
        sock.set_nonblocking(true)?;
        Ok(Self { sock, sent: 0 })
    }

    /// Send one byte to the socket itself and read it back (loopback delivers it within
    /// the send). Errors are ignored: warming is an optimisation.
    pub fn warm(&mut self) {
        let mut b = [0u8; 8];
        if self.sock.send(&[0]).is_ok() {
            self.sent += 1;
        }
        // Drain whatever is there (normally exactly the byte just sent).
        while self.sock.recv(&mut b).is_ok() {}
    }

    /// Warm-up datagrams sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_warm_up_comes_back_and_nothing_accumulates() {
        let mut w = PathWarmer::new().unwrap();
        for _ in 0..1000 {
            w.warm();
        }
        assert_eq!(w.sent(), 1000);
        let mut b = [0u8; 8];
        assert!(w.sock.recv(&mut b).is_err(), "the socket is drained");
    }
}
