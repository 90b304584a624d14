//! Batched UDP I/O on Linux: many datagrams per system call with `recvmmsg` / `sendmmsg`,
//! for the processes that move thousands of datagrams a second over one socket (the
//! controller and the plant fleet). Both calls are non-blocking (`MSG_DONTWAIT`): the
//! caller waits for readiness its own way (`epoll`, `poll`), except
//! [`RecvBatch::recv_wait`], which sleeps in the kernel on a blocking socket (the
//! controller's I/O thread).
//!
//! Buffers are allocated once (fixed slot count and slot size); the kernel's pointers into
//! them are rebuilt just before each call, so the batches may be moved freely. A datagram
//! longer than a slot is delivered truncated with [`Received::truncated`] set (the wire
//! decoder rejects it). [`RecvBatch`] also returns the kernel's `SO_TIMESTAMPNS` arrival
//! stamp of each datagram when the socket has it enabled ([`enable_timestamps`]).
//!
//! Used by the controller, the plant fleet and `netem-proxy`'s datapath (which needs a
//! slot size of its own, [`RecvBatch::with_slot`], sends through connected sockets,
//! [`SendBatch::push_connected`], and retries after partial sends, [`SendBatch::send_all`]).

use std::io;
use std::mem::{size_of, zeroed};
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, SocketAddrV6};
use std::os::fd::RawFd;

/// Bytes of one slot (the wire protocol's datagrams are at most `proto::wire::MAX_DATAGRAM`,
/// 1,400 bytes).
pub const SLOT: usize = 2048;

/// Control-message space per datagram (one `SCM_TIMESTAMPNS`, with room to spare).
const CTRL: usize = 64;

/// One received datagram (borrowed from the batch).
#[derive(Debug)]
pub struct Received<'a> {
    pub bytes: &'a [u8],
    /// `None` for an address family other than IPv4/IPv6.
    pub from: Option<SocketAddr>,
    /// Kernel arrival time, `CLOCK_REALTIME` ns (`SO_TIMESTAMPNS`), when available.
    pub stamp_ns: Option<i128>,
    /// The datagram was longer than the slot ([`SLOT`] unless set) and was cut.
    pub truncated: bool,
}

/// Receive side: up to `cap` datagrams per [`recv`](Self::recv).
pub struct RecvBatch {
    bufs: Vec<u8>,
    addrs: Vec<libc::sockaddr_storage>,
    iovs: Vec<libc::iovec>,
    ctrl: Vec<[u64; CTRL / 8]>,
    hdrs: Vec<libc::mmsghdr>,
    slot: usize,
    n: usize,
}

// SAFETY: the raw pointers inside `iovs`/`hdrs` only ever point into this struct's own
// buffers and are rewritten before every system call; nothing is shared.
unsafe impl Send for RecvBatch {}

impl RecvBatch {
    /// `cap` datagrams of up to [`SLOT`] bytes.
    pub fn new(cap: usize) -> Self {
        Self::with_slot(cap, SLOT)
    }

    /// `cap` datagrams of up to `slot` bytes each (both at least 1).
    pub fn with_slot(cap: usize, slot: usize) -> Self {
        let (cap, slot) = (cap.max(1), slot.max(1));
        // SAFETY: all-zero is a valid value of these plain C structs.
        let (addr, iov, hdr) = unsafe {
            (
                zeroed::<libc::sockaddr_storage>(),
                zeroed::<libc::iovec>(),
                zeroed::<libc::mmsghdr>(),
            )
        };
        Self {
            bufs: vec![0; cap * slot],
            addrs: vec![addr; cap],
            iovs: vec![iov; cap],
            ctrl: vec![[0; CTRL / 8]; cap],
            hdrs: vec![hdr; cap],
            slot,
            n: 0,
        }
    }

    /// Datagrams this batch can take per call.
    pub fn capacity(&self) -> usize {
        self.hdrs.len()
    }

    /// One `recvmmsg(MSG_DONTWAIT)`: the number of datagrams now in the batch (>= 1), or
    /// `WouldBlock` when none is waiting.
    pub fn recv(&mut self, fd: RawFd) -> io::Result<usize> {
        self.recv_flags(fd, libc::MSG_DONTWAIT)
    }

    /// One `recvmmsg(MSG_WAITFORONE)` on a blocking socket: sleeps in the kernel until a
    /// datagram arrives (woken directly by it: no `epoll` round), then takes what else is
    /// queued without waiting. `WouldBlock` when the socket's receive timeout
    /// (`SO_RCVTIMEO`, [`set_recv_timeout`]) passed first.
    pub fn recv_wait(&mut self, fd: RawFd) -> io::Result<usize> {
        self.recv_flags(fd, libc::MSG_WAITFORONE)
    }

    fn recv_flags(&mut self, fd: RawFd, flags: libc::c_int) -> io::Result<usize> {
        self.n = 0;
        let (cap, slot) = (self.hdrs.len(), self.slot);
        for i in 0..cap {
            self.iovs[i] = libc::iovec {
                iov_base: self.bufs[i * slot..].as_mut_ptr().cast(),
                iov_len: slot,
            };
            let h = &mut self.hdrs[i].msg_hdr;
            h.msg_name = (&mut self.addrs[i] as *mut libc::sockaddr_storage).cast();
            h.msg_namelen = size_of::<libc::sockaddr_storage>() as libc::socklen_t;
            h.msg_iov = &mut self.iovs[i];
            h.msg_iovlen = 1;
            h.msg_control = self.ctrl[i].as_mut_ptr().cast();
            h.msg_controllen = CTRL as _;
            h.msg_flags = 0;
            self.hdrs[i].msg_len = 0;
        }
        // SAFETY: `hdrs` holds `cap` headers whose pointers reference live buffers of
        // the sizes given (set just above); the kernel writes only within them.
        let rc = unsafe {
            libc::recvmmsg(
                fd,
                self.hdrs.as_mut_ptr(),
                cap as libc::c_uint,
                flags,
                std::ptr::null_mut(),
            )
        };
        if rc < 0 {
            return Err(io::Error::last_os_error());
        }
        if rc == 0 {
            return Err(io::ErrorKind::WouldBlock.into());
        }
        self.n = rc as usize;
        Ok(self.n)
    }

    /// Datagrams of the last [`recv`](Self::recv).
    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The `i`-th datagram of the last [`recv`](Self::recv) (`i < len()`).
    pub fn get(&self, i: usize) -> Received<'_> {
        assert!(i < self.n, "datagram {i} of {}", self.n);
        let h = &self.hdrs[i];
        let slot = self.slot;
        let len = (h.msg_len as usize).min(slot);
        // SAFETY: the header was filled by the kernel in the last recv and points to our
        // control buffer.
        let stamp_ns = unsafe { timestamp_ns(&h.msg_hdr) };
        Received {
            bytes: &self.bufs[i * slot..i * slot + len],
            from: from_storage(&self.addrs[i]),
            stamp_ns,
            truncated: h.msg_hdr.msg_flags & libc::MSG_TRUNC != 0,
        }
    }

    /// The datagrams of the last [`recv`](Self::recv), in arrival order.
    pub fn iter(&self) -> impl Iterator<Item = Received<'_>> {
        (0..self.n).map(move |i| self.get(i))
    }
}

/// How often [`SendBatch::send_all`] retries a full socket buffer (`EAGAIN`), yielding in
/// between, before the datagram counts as a send error.
pub const FULL_RETRIES: u32 = 200;

/// Send side: datagrams queued with [`push`](Self::push), sent by
/// [`send`](Self::send) with as few `sendmmsg` calls as the kernel allows.
pub struct SendBatch {
    bufs: Vec<u8>,
    lens: Vec<usize>,
    addrs: Vec<(libc::sockaddr_storage, libc::socklen_t)>,
    iovs: Vec<libc::iovec>,
    hdrs: Vec<libc::mmsghdr>,
    slot: usize,
    /// Queued datagrams; `sent` of them already went out.
    n: usize,
    sent: usize,
}

// SAFETY: as for RecvBatch, the raw pointers only reference the struct's own buffers.
unsafe impl Send for SendBatch {}

impl SendBatch {
    /// Room for `cap` datagrams of up to [`SLOT`] bytes.
    pub fn new(cap: usize) -> Self {
        Self::with_slot(cap, SLOT)
    }

    /// Room for `cap` datagrams of up to `slot` bytes each (both at least 1).
    pub fn with_slot(cap: usize, slot: usize) -> Self {
        let (cap, slot) = (cap.max(1), slot.max(1));
        // SAFETY: all-zero is a valid value of these plain C structs.
        let (addr, iov, hdr) = unsafe {
            (
                zeroed::<libc::sockaddr_storage>(),
                zeroed::<libc::iovec>(),
                zeroed::<libc::mmsghdr>(),
            )
        };
        Self {
            bufs: vec![0; cap * slot],
            lens: vec![0; cap],
            addrs: vec![(addr, 0); cap],
            iovs: vec![iov; cap],
            hdrs: vec![hdr; cap],
            slot,
            n: 0,
            sent: 0,
        }
    }

    /// Datagrams queued and not yet sent.
    pub fn pending(&self) -> usize {
        self.n - self.sent
    }

    pub fn is_full(&self) -> bool {
        self.n == self.hdrs.len()
    }

    /// Queue `bytes` for `to`. Returns `false` (nothing queued) when the batch is full
    /// or the datagram is longer than the slot ([`SLOT`] unless set).
    pub fn push(&mut self, bytes: &[u8], to: SocketAddr) -> bool {
        self.push_to(bytes, Some(to))
    }

    /// Queue `bytes` with no destination address, for a connected socket (the batch must
    /// then be sent through one). Returns `false` as [`push`](Self::push).
    pub fn push_connected(&mut self, bytes: &[u8]) -> bool {
        self.push_to(bytes, None)
    }

    fn push_to(&mut self, bytes: &[u8], to: Option<SocketAddr>) -> bool {
        if self.is_full() || bytes.len() > self.slot {
            return false;
        }
        let (i, slot) = (self.n, self.slot);
        self.bufs[i * slot..i * slot + bytes.len()].copy_from_slice(bytes);
        self.lens[i] = bytes.len();
        // SAFETY: all-zero is a valid sockaddr_storage; length 0 = no address.
        self.addrs[i] = to.map_or((unsafe { zeroed() }, 0), to_storage);
        self.n += 1;
        true
    }

    /// Send what is queued: `Ok(k)` = `k` more went out; `WouldBlock` when the socket's
    /// buffer is full (the rest stays queued: call again when writable); another error
    /// refers to the first unsent datagram, which is then dropped from the queue (so a
    /// bad destination cannot block the rest). The queue empties once all went out.
    pub fn send(&mut self, fd: RawFd) -> io::Result<usize> {
        let mut total = 0;
        while self.sent < self.n {
            match self.one_call(fd) {
                Ok(k) => {
                    self.sent += k;
                    total += k;
                }
                Err(e) => {
                    if e.kind() != io::ErrorKind::WouldBlock
                        && e.kind() != io::ErrorKind::Interrupted
                    {
                        self.sent += 1;
                        self.reset_if_done();
                    }
                    if total > 0 && e.kind() == io::ErrorKind::WouldBlock {
                        return Ok(total);
                    }
                    return Err(e);
                }
            }
        }
        self.reset_if_done();
        Ok(total)
    }

    /// One `sendmmsg` of the unsent datagrams `sent..n`: how many the kernel took (the
    /// caller advances `sent`).
    fn one_call(&mut self, fd: RawFd) -> io::Result<usize> {
        let (from, count, slot) = (self.sent, self.n - self.sent, self.slot);
        for i in from..self.n {
            self.iovs[i] = libc::iovec {
                iov_base: self.bufs[i * slot..].as_mut_ptr().cast(),
                iov_len: self.lens[i],
            };
            let h = &mut self.hdrs[i].msg_hdr;
            h.msg_name = if self.addrs[i].1 == 0 {
                std::ptr::null_mut()
            } else {
                (&mut self.addrs[i].0 as *mut libc::sockaddr_storage).cast()
            };
            h.msg_namelen = self.addrs[i].1;
            h.msg_iov = &mut self.iovs[i];
            h.msg_iovlen = 1;
            h.msg_control = std::ptr::null_mut();
            h.msg_controllen = 0;
            h.msg_flags = 0;
        }
        // SAFETY: headers `from..n` reference live buffers of the lengths given, set
        // just above; the kernel only reads them.
        let rc = unsafe {
            libc::sendmmsg(
                fd,
                self.hdrs[from..].as_mut_ptr(),
                count as libc::c_uint,
                libc::MSG_DONTWAIT,
            )
        };
        if rc < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(rc as usize)
    }

    /// Send everything queued through `fd`, in order, and empty the queue; `done(i,
    /// result)` is called once per datagram (`i` = its position in the queue). Unlike
    /// [`send`](Self::send) this does not give up on a full socket buffer: `WouldBlock`
    /// is retried up to [`FULL_RETRIES`] times in a row, yielding in between, before the
    /// datagram counts as failed; a pending ICMP error (`ECONNREFUSED`, reported on this
    /// call but caused by an earlier datagram) is retried once per datagram. For a
    /// forwarder that must not hold datagrams back (`netem-proxy`).
    pub fn send_all(&mut self, fd: RawFd, mut done: impl FnMut(usize, io::Result<()>)) {
        let (mut full, mut refused_at) = (0u32, usize::MAX);
        while self.sent < self.n {
            let at = self.sent;
            match self.one_call(fd) {
                Ok(k) if k > 0 => {
                    for j in at..at + k {
                        done(j, Ok(()));
                    }
                    self.sent += k;
                    full = 0;
                }
                Ok(_) => {
                    done(at, Err(io::Error::other("sendmmsg sent nothing")));
                    self.sent += 1;
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                    ) && full < FULL_RETRIES =>
                {
                    full += 1;
                    std::thread::yield_now();
                }
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused && refused_at != at => {
                    refused_at = at;
                }
                Err(e) => {
                    done(at, Err(e));
                    self.sent += 1;
                    full = 0;
                }
            }
        }
        self.n = 0;
        self.sent = 0;
    }

    fn reset_if_done(&mut self) {
        if self.sent >= self.n {
            self.n = 0;
            self.sent = 0;
        }
    }
}

fn to_storage(a: SocketAddr) -> (libc::sockaddr_storage, libc::socklen_t) {
    // SAFETY: all-zero is valid; we write one sockaddr_in/in6 at its start, which fits.
    unsafe {
        let mut s: libc::sockaddr_storage = zeroed();
        match a {
            SocketAddr::V4(v4) => {
                let p = (&mut s as *mut libc::sockaddr_storage).cast::<libc::sockaddr_in>();
                (*p).sin_family = libc::AF_INET as libc::sa_family_t;
                (*p).sin_port = v4.port().to_be();
                (*p).sin_addr.s_addr = u32::from(*v4.ip()).to_be();
                (s, size_of::<libc::sockaddr_in>() as libc::socklen_t)
            }
            SocketAddr::V6(v6) => {
                let p = (&mut s as *mut libc::sockaddr_storage).cast::<libc::sockaddr_in6>();
                (*p).sin6_family = libc::AF_INET6 as libc::sa_family_t;
                (*p).sin6_port = v6.port().to_be();
                (*p).sin6_addr.s6_addr = v6.ip().octets();
                (*p).sin6_flowinfo = v6.flowinfo();
                (*p).sin6_scope_id = v6.scope_id();
                (s, size_of::<libc::sockaddr_in6>() as libc::socklen_t)
            }
        }
    }
}

/// The address a `sockaddr_storage` filled by the kernel holds (`None` for a family other
/// than IPv4 and IPv6).
pub fn from_storage(a: &libc::sockaddr_storage) -> Option<SocketAddr> {
    // SAFETY: the family field tells which sockaddr type the storage holds.
    unsafe {
        match a.ss_family as libc::c_int {
            libc::AF_INET => {
                let s: &libc::sockaddr_in = &*(a as *const libc::sockaddr_storage).cast();
                Some(SocketAddr::V4(SocketAddrV4::new(
                    Ipv4Addr::from(u32::from_be(s.sin_addr.s_addr)),
                    u16::from_be(s.sin_port),
                )))
            }
            libc::AF_INET6 => {
                let s: &libc::sockaddr_in6 = &*(a as *const libc::sockaddr_storage).cast();
                Some(SocketAddr::V6(SocketAddrV6::new(
                    Ipv6Addr::from(s.sin6_addr.s6_addr),
                    u16::from_be(s.sin6_port),
                    s.sin6_flowinfo,
                    s.sin6_scope_id,
                )))
            }
            _ => None,
        }
    }
}

/// Ask the kernel to stamp every datagram arriving on `fd` (`SO_TIMESTAMPNS`,
/// `CLOCK_REALTIME`); [`Received::stamp_ns`] then carries it.
pub fn enable_timestamps(fd: RawFd) -> io::Result<()> {
    set_option(fd, libc::SO_TIMESTAMPNS, &(1 as libc::c_int))
}

/// Bound how long a blocking receive on `fd` sleeps (`SO_RCVTIMEO`; zero would mean
/// forever, so it is at least 1 us).
pub fn set_recv_timeout(fd: RawFd, d: std::time::Duration) -> io::Result<()> {
    let tv = libc::timeval {
        tv_sec: d.as_secs() as libc::time_t,
        tv_usec: (d.subsec_micros() as libc::suseconds_t).max(if d.as_secs() == 0 { 1 } else { 0 }),
    };
    set_option(fd, libc::SO_RCVTIMEO, &tv)
}

/// Wait until `fd` can take a datagram again, at most `timeout_ms`; false on timeout.
pub fn wait_writable(fd: RawFd, timeout_ms: i32) -> bool {
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLOUT,
        revents: 0,
    };
    // SAFETY: one valid pollfd that we own.
    unsafe { libc::poll(&mut p, 1, timeout_ms) > 0 }
}

/// `CLOCK_REALTIME` now, in nanoseconds.
pub fn realtime_ns() -> i128 {
    // SAFETY: all-zero is a valid timespec; clock_gettime writes into the one we own.
    let mut ts: libc::timespec = unsafe { zeroed() };
    // SAFETY: as above.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128
}

/// How long (s) before `realtime_now_ns` the kernel stamped a datagram, if plausible: in
/// `[0, 1)` s. A stamp in the future or older than 1 s (a realtime clock step) is None.
pub fn stamp_age(stamp_ns: Option<i128>, realtime_now_ns: i128) -> Option<f64> {
    let age = (realtime_now_ns - stamp_ns?) as f64 * 1e-9;
    (0.0..1.0).contains(&age).then_some(age)
}

/// Ask the kernel for a receive buffer of `bytes` (capped at `net.core.rmem_max`) and a
/// send buffer of the same size (capped at `wmem_max`). Best effort.
pub fn set_buffers(fd: RawFd, bytes: libc::c_int) {
    for opt in [libc::SO_RCVBUF, libc::SO_SNDBUF] {
        set_int_option(fd, opt, bytes);
    }
}

/// Ask the kernel for a receive buffer of `bytes` (capped at `net.core.rmem_max`). Best
/// effort: a refusal leaves the default size.
pub fn set_rcvbuf(fd: RawFd, bytes: libc::c_int) {
    set_int_option(fd, libc::SO_RCVBUF, bytes);
}

fn set_int_option(fd: RawFd, opt: libc::c_int, value: libc::c_int) {
    // Best effort: a refused size leaves the kernel's default.
    let _ = set_option(fd, opt, &value);
}

/// `setsockopt(SOL_SOCKET, opt)` with the plain-data value `value` (a `c_int`, a
/// `timeval`).
fn set_option<T: Copy>(fd: RawFd, opt: libc::c_int, value: &T) -> io::Result<()> {
    // SAFETY: `value` is plain data of the size given and outlives the call; a bad
    // descriptor or option only makes the call fail.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            opt,
            (value as *const T).cast(),
            size_of::<T>() as libc::socklen_t,
        )
    };
    if rc < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// The kernel's `SCM_TIMESTAMPNS` arrival stamp (realtime ns) among the control messages of
/// `msg`, if any.
///
/// # Safety
/// `msg` must have been filled by a successful `recvmsg`/`recvmmsg` whose control buffer it
/// still points to.
pub unsafe fn timestamp_ns(msg: &libc::msghdr) -> Option<i128> {
    let mut stamp = None;
    // SAFETY (caller): CMSG_* walk the control buffer `msg` describes, bounded by
    // msg_controllen.
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(msg);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                let ts: libc::timespec = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast());
                stamp = Some(ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128);
            }
            c = libc::CMSG_NXTHDR(msg, c);
        }
    }
    stamp
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::fd::AsRawFd;

    #[test]
    fn a_batch_goes_out_and_comes_back_in_order_with_sources() {
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let to = b.local_addr().unwrap();
        let mut out = SendBatch::new(8);
        for k in 0..8u8 {
            assert!(out.push(&[k; 3], to));
        }
        assert!(!out.push(&[9], to), "full");
        assert_eq!(out.send(a.as_raw_fd()).unwrap(), 8);
        assert_eq!(out.pending(), 0);
        let mut inb = RecvBatch::new(4);
        let mut got = Vec::new();
        while got.len() < 8 {
            match inb.recv(b.as_raw_fd()) {
                Ok(n) => {
                    assert!(n <= 4);
                    for i in 0..n {
                        let r = inb.get(i);
                        assert_eq!(r.from, Some(a.local_addr().unwrap()));
                        assert!(!r.truncated);
                        got.push(r.bytes.to_vec());
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::yield_now(),
                Err(e) => panic!("{e}"),
            }
        }
        assert_eq!(got, (0..8u8).map(|k| vec![k; 3]).collect::<Vec<_>>());
        assert_eq!(
            inb.recv(b.as_raw_fd()).unwrap_err().kind(),
            io::ErrorKind::WouldBlock
        );
    }

    #[test]
    fn oversize_datagrams_are_flagged_truncated() {
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        b.set_nonblocking(true).unwrap();
        a.send_to(&vec![7u8; SLOT + 10], b.local_addr().unwrap())
            .unwrap();
        let mut inb = RecvBatch::new(2);
        let n = loop {
            match inb.recv(b.as_raw_fd()) {
                Ok(n) => break n,
                Err(_) => std::thread::yield_now(),
            }
        };
        assert_eq!(n, 1);
        let r = inb.get(0);
        assert!(r.truncated);
        assert_eq!(r.bytes.len(), SLOT);
    }

    #[test]
    fn custom_slots_addresses_truncation_and_send_all() {
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let (aa, ba) = (a.local_addr().unwrap(), b.local_addr().unwrap());
        let payloads: Vec<Vec<u8>> = (0..5u8).map(|k| vec![k; 3 + k as usize]).collect();
        let mut out = SendBatch::with_slot(8, 7);
        assert!(!out.push(&[0; 8], ba), "longer than the slot");
        for p in &payloads {
            assert!(out.push(p, ba));
        }
        let mut ok = Vec::new();
        out.send_all(a.as_raw_fd(), |i, r| {
            r.unwrap();
            ok.push(i);
        });
        assert_eq!(ok, vec![0, 1, 2, 3, 4]);
        assert_eq!(out.pending(), 0);
        let mut rb = RecvBatch::with_slot(4, 6);
        let mut got = Vec::new();
        while got.len() < 5 {
            match rb.recv(b.as_raw_fd()) {
                Ok(_) => got.extend(rb.iter().map(|d| (d.bytes.to_vec(), d.from, d.truncated))),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::yield_now(),
                Err(e) => panic!("{e}"),
            }
        }
        for (k, (data, from, trunc)) in got.iter().enumerate() {
            let want = &payloads[k];
            assert_eq!(*from, Some(aa));
            assert_eq!(*trunc, want.len() > 6);
            assert_eq!(data[..], want[..want.len().min(6)]);
        }
        let v6: SocketAddr = "[::1]:4242".parse().unwrap();
        let (st, _) = to_storage(v6);
        assert_eq!(from_storage(&st), Some(v6));
        assert!(matches!(rb.recv(b.as_raw_fd()), Err(e) if e.kind() == io::ErrorKind::WouldBlock));
    }

    #[test]
    fn connected_sends_and_kernel_stamps() {
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        enable_timestamps(b.as_raw_fd()).unwrap();
        a.connect(b.local_addr().unwrap()).unwrap();
        let before = realtime_ns();
        let mut out = SendBatch::new(4);
        for k in 0..3u8 {
            assert!(out.push_connected(&[k]));
        }
        let mut n_ok = 0;
        out.send_all(a.as_raw_fd(), |_, r| {
            r.unwrap();
            n_ok += 1;
        });
        assert_eq!(n_ok, 3);
        let mut rb = RecvBatch::new(8);
        let mut got = Vec::new();
        while got.len() < 3 {
            match rb.recv(b.as_raw_fd()) {
                Ok(_) => got.extend(rb.iter().map(|d| (d.bytes.to_vec(), d.stamp_ns))),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::yield_now(),
                Err(e) => panic!("{e}"),
            }
        }
        let now = realtime_ns();
        for (k, (data, stamp)) in got.iter().enumerate() {
            assert_eq!(data, &vec![k as u8]);
            let s = stamp.expect("SO_TIMESTAMPNS stamp");
            assert!(
                s >= before - 1_000_000 && s <= now,
                "{s} not in [{before}, {now}]"
            );
            let age = stamp_age(*stamp, now).unwrap();
            assert!((0.0..0.5).contains(&age), "{age}");
        }
        assert_eq!(stamp_age(None, now), None);
        assert_eq!(stamp_age(Some(now + 1_000_000), now), None, "future");
        assert_eq!(stamp_age(Some(now - 2_000_000_000), now), None, "stale");
    }

    #[test]
    fn send_all_reports_a_send_error_per_datagram_and_goes_on() {
        // A connected socket and a queued datagram with an explicit IPv6 destination:
        // the IPv4 socket refuses that one (EAFNOSUPPORT/EINVAL); the others go out.
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        b.set_nonblocking(true).unwrap();
        let mut out = SendBatch::new(4);
        assert!(out.push(&[1], b.local_addr().unwrap()));
        assert!(out.push(&[2], "[::1]:9".parse().unwrap()));
        assert!(out.push(&[3], b.local_addr().unwrap()));
        let mut res = Vec::new();
        out.send_all(a.as_raw_fd(), |i, r| res.push((i, r.is_ok())));
        assert_eq!(res, vec![(0, true), (1, false), (2, true)]);
        assert_eq!(out.pending(), 0);
        assert!(out.push(&[4], b.local_addr().unwrap()), "queue reusable");
    }
}
