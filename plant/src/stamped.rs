//! Receiving with the kernel's arrival timestamp (`SO_TIMESTAMPNS`, `CLOCK_REALTIME`), so
//! the plant can measure how long a command waited between reaching its socket and taking
//! effect (the command-to-effect latency).

use std::io;
use std::mem::{size_of, zeroed};
use std::net::SocketAddr;
use std::os::fd::AsRawFd;

/// Ask the kernel to timestamp every datagram arriving on `fd`'s socket.
pub fn enable_timestamps(fd: &impl AsRawFd) -> io::Result<()> {
    shell::mmsg::enable_timestamps(fd.as_raw_fd())
}

/// One non-blocking `recvmsg`: `(length, source, kernel arrival time in realtime ns)`.
/// `WouldBlock` when nothing is waiting.
pub fn recv_stamped(
    fd: &impl AsRawFd,
    buf: &mut [u8],
) -> io::Result<(usize, SocketAddr, Option<i128>)> {
    // SAFETY: all pointers reference live locals of the right sizes for recvmsg.
    unsafe {
        let mut addr: libc::sockaddr_storage = zeroed();
        let mut iov = libc::iovec {
            iov_base: buf.as_mut_ptr().cast(),
            iov_len: buf.len(),
        };
        let mut cbuf = [0u64; 16];
        let mut msg: libc::msghdr = zeroed();
        msg.msg_name = (&mut addr as *mut libc::sockaddr_storage).cast();
        msg.msg_namelen = size_of::<libc::sockaddr_storage>() as libc::socklen_t;
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = cbuf.as_mut_ptr().cast();
        msg.msg_controllen = size_of::<[u64; 16]>() as _;
        let n = libc::recvmsg(fd.as_raw_fd(), &mut msg, libc::MSG_DONTWAIT);
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        let stamp = shell::mmsg::timestamp_ns(&msg);
        let from = shell::mmsg::from_storage(&addr)
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidData, "unknown address family"))?;
        Ok((n as usize, from, stamp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shell::mmsg::realtime_ns;

    fn age(stamp_ns: Option<i128>) -> Option<f64> {
        shell::mmsg::stamp_age(stamp_ns, realtime_ns())
    }

    #[test]
    fn an_implausible_stamp_has_no_age() {
        assert_eq!(age(None), None);
        assert_eq!(age(Some(realtime_ns() + 1_000_000_000)), None);
        assert_eq!(age(Some(realtime_ns() - 5_000_000_000)), None);
        let a = age(Some(realtime_ns() - 1_000_000)).unwrap();
        assert!((0.001..0.5).contains(&a), "{a}");
    }

    #[test]
    fn stamps_and_source_address() {
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        enable_timestamps(&a).unwrap();
        let mut buf = [0u8; 16];
        assert_eq!(
            recv_stamped(&a, &mut buf).unwrap_err().kind(),
            io::ErrorKind::WouldBlock
        );
        let before = realtime_ns();
        b.send_to(b"hi", a.local_addr().unwrap()).unwrap();
        a.set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .unwrap();
        let mut peek = [0u8; 1];
        let _ = a.peek(&mut peek);
        let (n, from, stamp) = recv_stamped(&a, &mut buf).unwrap();
        assert_eq!((&buf[..n], from), (&b"hi"[..], b.local_addr().unwrap()));
        let s = stamp.unwrap();
        assert!(s >= before - 1_000_000 && s <= realtime_ns());
    }
}
