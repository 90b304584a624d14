//! Linux network namespaces made by a test (root): DDS discovery multicasts on every
//! interface it finds, so every DDS peer of the tests runs inside a namespace that holds
//! only its own loopback (multicast on) and the veth links the test adds. Each namespace
//! is deleted when dropped; drop the processes in it first (declare them after it).

use crate::Proc;
use std::path::Path;
use std::process::{Command, Stdio};

/// A network namespace, deleted on drop.
pub struct NetNs {
    name: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {args:?}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {args:?}: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Why namespaces cannot be made here (not root, no `ip`), if so.
pub fn unavailable() -> Option<String> {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        return Some("network namespaces need root".into());
    }
    match Command::new("ip").arg("-V").output() {
        Ok(o) if o.status.success() => None,
        _ => Some("the `ip` tool (iproute2) is missing".into()),
    }
}

impl NetNs {
    /// A fresh namespace `isp-TAG-PID` with its loopback up, multicast on and routed.
    pub fn new(tag: &str) -> Result<NetNs, String> {
        let name = format!("isp-{tag}-{}", std::process::id());
        let _ = ip(&["netns", "del", &name]);
        ip(&["netns", "add", &name])?;
        let ns = NetNs { name };
        ns.exec_ip(&["link", "set", "lo", "up"])?;
        ns.exec_ip(&["link", "set", "lo", "multicast", "on"])?;
        ns.exec_ip(&["route", "add", "224.0.0.0/4", "dev", "lo"])?;
        Ok(ns)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Run `ip ARGS` inside the namespace.
    pub fn exec_ip(&self, args: &[&str]) -> Result<(), String> {
        ip(&[&["netns", "exec", &self.name, "ip"], args].concat())
    }

    /// The names of the namespace's interfaces.
    pub fn interfaces(&self) -> Vec<String> {
        let out = Command::new("ip")
            .args(["netns", "exec", &self.name, "ip", "-o", "link"])
            .output()
            .expect("ip -o link");
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split(':').nth(1))
            .map(|n| n.trim().split('@').next().unwrap_or("").to_string())
            .collect()
    }

    /// Assert the namespace has exactly the interfaces `want` (so no DDS packet can reach
    /// the machine's real interfaces).
    pub fn assert_interfaces(&self, want: &[&str]) {
        let mut got = self.interfaces();
        got.sort();
        let mut want: Vec<String> = want.iter().map(|s| s.to_string()).collect();
        want.sort();
        assert_eq!(got, want, "interfaces of namespace {}", self.name);
    }

    /// Move the calling thread into the namespace (`setns`): the threads and processes it
    /// starts afterwards live there too, so a test's in-process DDS participants do.
    pub fn enter(&self) -> Result<(), String> {
        let path = format!("/run/netns/{}", self.name);
        let f = std::fs::File::open(&path).map_err(|e| format!("{path}: {e}"))?;
        use std::os::fd::AsRawFd;
        // SAFETY: setns reads the open namespace file descriptor and changes only the
        // calling thread's network namespace.
        if unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) } != 0 {
            return Err(format!("setns {path}: {}", std::io::Error::last_os_error()));
        }
        Ok(())
    }

    /// A command running `program ARGS` inside the namespace.
    pub fn command(&self, program: &Path, args: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name])
            .arg(program)
            .args(args)
            .env_remove("CARGO")
            .stdin(Stdio::null())
            .stderr(Stdio::inherit());
        c
    }

    /// Start the workspace binary `name ARGS` inside the namespace, stdout piped.
    pub fn start(&self, name: &str, args: &[&str]) -> Proc {
        self.spawn(&crate::bin(name), args)
    }

    /// Start `program ARGS` inside the namespace, stdout piped.
    pub fn spawn(&self, program: &Path, args: &[&str]) -> Proc {
        let child = self
            .command(program, args)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {} in {}: {e}", program.display(), self.name));
        Proc(child)
    }

    /// Join this namespace and `other` by a veth pair `a` (here, address `a_addr`, e.g.
    /// `10.9.0.1/24`) and `b` (there, `b_addr`).
    pub fn veth(
        &self,
        a: &str,
        a_addr: &str,
        other: &NetNs,
        b: &str,
        b_addr: &str,
    ) -> Result<(), String> {
        self.exec_ip(&[
            "link",
            "add",
            a,
            "type",
            "veth",
            "peer",
            "name",
            b,
            "netns",
            &other.name,
        ])?;
        self.exec_ip(&["addr", "add", a_addr, "dev", a])?;
        self.exec_ip(&["link", "set", a, "up"])?;
        other.exec_ip(&["addr", "add", b_addr, "dev", b])?;
        other.exec_ip(&["link", "set", b, "up"])?;
        Ok(())
    }
}

impl Drop for NetNs {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.name]);
    }
}
