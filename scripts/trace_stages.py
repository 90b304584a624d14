#!/usr/bin/env python3
"""Stages of the iSpace loop in an ftrace text dump (scripts/trace-loop.sh).

From each release of a sensor packet by the proxy's datapath thread to the controller,
follow the packet and its reply through the kernel and both processes:

  a  proxy sendmmsg (to the controller)  -> the packet enters loopback (netif_rx)
  b  netif_rx                            -> the controller's recvmmsg returns it
       b1 netif_rx -> sched_wakeup(controller)   (loopback delivery, socket wake-up)
       b2 wakeup   -> the controller runs         (waiting for a CPU)
       b3 runs     -> recvmmsg returns            (the rest of its wake-up)
  c  controller recvmmsg returns         -> its sendmmsg starts (the core's work)
  d  controller sendmmsg                 -> the reply enters loopback
  e  netif_rx                            -> the proxy's recvmmsg returns it
  f  proxy recvmmsg returns              -> its sendmmsg to the plant starts
  g  proxy sendmmsg                      -> the reply enters loopback toward the plant

The proxy's listening socket is the one it answers plants through: the descriptor of its
most frequent sendmmsg right after a reply is received. Prints p25 / p50 / p75 / p90 / p99
(us) of every stage, and the stages' medians over the slowest 5 % of loops (the tail).
"""
import re
import sys
from collections import Counter

PAT = re.compile(r"^\s*(.+?)-(\d+)\s+\[(\d+)\]\s+\S+\s+([\d.]+):\s+(\w+):?\s*(.*)$")
PROXY, CTRL = "netem-datapath", "controller-io"


def load(path):
    ev = []
    with open(path) as f:
        for line in f:
            m = PAT.match(line)
            if m:
                ev.append((float(m.group(4)), m.group(1), m.group(5), m.group(6)))
    return ev


def is_recv_ok(e, comm):
    # A recvmmsg that returned datagrams (not -EAGAIN / -ETIMEDOUT, which end in 5 or e).
    return e[1] == comm and e[2] == "sys_recvmmsg" and "->" in e[3] and not e[3].endswith(("5", "e"))


def fd_of(e):
    m = re.search(r"fd: (0x[0-9a-f]+)", e[3])
    return m.group(1) if m else None


def main(path):
    ev = load(path)
    n = len(ev)

    def find(j, cond, limit=2e-3):
        t0 = ev[j][0]
        while j < n and ev[j][0] - t0 < limit:
            if cond(ev[j]):
                return j
            j += 1
        return None

    # The listening socket: where the proxy sends right after receiving a reply.
    fds = Counter()
    for i, e in enumerate(ev):
        if is_recv_ok(e, PROXY):
            j = find(i + 1, lambda x: x[1] == PROXY and x[2] == "sys_sendmmsg" and "->" not in x[3], 1e-4)
            if j is not None:
                fds[fd_of(ev[j])] += 1
    if not fds:
        sys.exit("no proxy traffic in the trace")
    listen = fds.most_common(1)[0][0]
    names = ["a", "b", "b1", "b2", "b3", "c", "d", "e", "f", "g", "a..g"]
    st = {k: [] for k in names}
    for i, e in enumerate(ev):
        if not (e[1] == PROXY and e[2] == "sys_sendmmsg" and "->" not in e[3] and fd_of(e) != listen):
            continue
        j1 = find(i, lambda x: x[1] == PROXY and x[2] == "netif_rx", 1e-3)
        if j1 is None:
            continue
        jw = find(j1, lambda x: x[2] == "sched_wakeup" and "comm=" + CTRL in x[3])
        js = find(j1, lambda x: x[2] == "sched_switch" and "next_comm=" + CTRL in x[3])
        j2 = find(j1, lambda x: is_recv_ok(x, CTRL))
        if None in (jw, js, j2) or not (jw <= js <= j2):
            continue
        j3 = find(j2, lambda x: x[1] == CTRL and x[2] == "sys_sendmmsg" and "->" not in x[3])
        j4 = j3 is not None and find(j3, lambda x: x[1] == CTRL and x[2] == "netif_rx", 1e-3)
        j5 = j4 and find(j4, lambda x: is_recv_ok(x, PROXY))
        j6 = j5 and find(j5, lambda x: x[1] == PROXY and x[2] == "sys_sendmmsg" and fd_of(x) == listen)
        j7 = j6 and find(j6, lambda x: x[1] == PROXY and x[2] == "netif_rx", 1e-3)
        if not j7:
            continue
        t = [ev[k][0] for k in (i, j1, j2, j3, j4, j5, j6, j7)]
        for k, name in enumerate(["a", "b", "c", "d", "e", "f", "g"]):
            st[name].append((t[k + 1] - t[k]) * 1e6)
        st["b1"].append((ev[jw][0] - t[1]) * 1e6)
        st["b2"].append((ev[js][0] - ev[jw][0]) * 1e6)
        st["b3"].append((t[2] - ev[js][0]) * 1e6)
        st["a..g"].append((t[7] - t[0]) * 1e6)

    print(f"{len(st['a'])} loops followed (proxy listening fd {listen})")
    total = st["a..g"]
    if not total:
        return
    cut = sorted(total)[int(0.95 * (len(total) - 1))]
    slow = [i for i, x in enumerate(total) if x >= cut]
    print("| stage | p25 | p50 | p75 | p90 | p99 | p50 of the slowest 5 % (us) |")
    print("|---|---|---|---|---|---|---|")
    for k in names:
        v = sorted(st[k])
        q = lambda p: v[min(len(v) - 1, int(p * len(v)))]
        w = sorted(st[k][i] for i in slow)
        print(f"| {k} | {q(0.25):.0f} | {q(0.5):.0f} | {q(0.75):.0f} | {q(0.9):.0f} | {q(0.99):.0f} | {w[len(w) // 2]:.0f} |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/trace-loop/trace.txt")
