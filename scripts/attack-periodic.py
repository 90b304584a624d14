#!/usr/bin/env python3
"""The proxy attacks of docs/RELIABILITY.md ("Under attack") in either loop, as pairs.

A controller (`--path turn90`) behind `netem-proxy --rtt RTT`, and the legitimate plant
run 2 N times through it, alternately without and with the attack: `flows` (1,024
sources of one 7-byte datagram each, sent before the run) or `flood` (one source,
127.0.2.1, sending up to 33,000 datagrams a second during the run). Each run prints its
J1, J, commands, RTT median and the tick at which its first turning command took effect
(from the plant's trajectory CSV); then the medians. Uses the release binaries
(`cargo build --release`), or those of ISPACE_BIN.

    python3 scripts/attack-periodic.py --attack flows --pairs 5 --loop periodic
"""

import argparse
import csv
import json
import os
import re
import socket
import subprocess
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.environ.get("ISPACE_BIN", os.path.join(ROOT, "target", "release"))


def server(cmd):
    """Start a server that prints `listening on ADDR`; the process and ADDR."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    for line in p.stdout:
        m = re.search(r"listening on (\S+)", line)
        if m:
            threading.Thread(target=lambda: [None for _ in p.stdout], daemon=True).start()
            return p, m.group(1)
    raise SystemExit("no address from " + " ".join(cmd))


def turn_onset(path):
    """The first tick at which the plant applied a command with a turn rate."""
    for r in csv.DictReader(open(path)):
        if abs(float(r["omega_ref"])) > 1e-9:
            return float(r["t"])
    return float("nan")


def run_plant(to, out, name, loop):
    summary, traj = os.path.join(out, name + ".json"), os.path.join(out, name + ".csv")
    subprocess.run(
        [os.path.join(BIN, "plant"), "--controller", to, "--bind", "127.0.0.1:0",
         "--path", "turn90", "--max-time", "60", "--loop", loop,
         "--summary-json", summary, "--csv", traj],
        env=dict(os.environ, RUST_LOG="warn"),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    v = json.load(open(summary))
    return v, turn_onset(traj)


def flows(host, port):
    socks = []
    for _ in range(1024):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.sendto(b"7 bytes", (host, port))
        socks.append(s)
    time.sleep(0.3)
    return socks


def flood(host, port, stop):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.2.1", 0))
    while not stop.is_set():
        for _ in range(33):
            try:
                s.sendto(b"flood!!", (host, port))
            except OSError:
                pass
        time.sleep(0.001)


def main():
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--attack", choices=["flows", "flood"], required=True)
    a.add_argument("--pairs", type=int, default=5)
    a.add_argument("--loop", choices=["periodic", "stop-and-wait"], default="periodic")
    a.add_argument("--rtt", default="const:0.2")
    args = a.parse_args()
    out = tempfile.mkdtemp(prefix="attack-periodic-")
    print("summaries and trajectory CSVs in", out, flush=True)
    ctl, ctl_addr = server([os.path.join(BIN, "controller"), "--listen", "127.0.0.1:0",
                            "--path", "turn90"])
    proxy, front = server([os.path.join(BIN, "netem-proxy"), "--listen", "127.0.0.1:0",
                           "--upstream", ctl_addr, "--rtt", args.rtt])
    host, port = front.rsplit(":", 1)
    port = int(port)
    j1 = {"without": [], "with": []}
    try:
        for i in range(2 * args.pairs):
            attacked = i % 2 == 1
            socks, stop, th = [], threading.Event(), None
            if attacked and args.attack == "flows":
                socks = flows(host, port)
            if attacked and args.attack == "flood":
                th = threading.Thread(target=flood, args=(host, port, stop))
                th.start()
            v, onset = run_plant(front, out, "run%d" % i, args.loop)
            stop.set()
            if th:
                th.join()
            for s in socks:
                s.close()
            k = "with" if attacked else "without"
            j1[k].append(v["j1"])
            print("run %d %-7s goal %s J1 %.4f J %.4f commands %d RTT p50 %.4f s, turn from %.2f s"
                  % (i, k, v["reached_goal"], v["j1"], v["j"], v["commands_applied"],
                     v["rtt_p50_s"], onset), flush=True)
    finally:
        proxy.terminate()
        ctl.terminate()
    med = lambda x: sorted(x)[len(x) // 2]
    print("%s loop, RTT %s, %s: J1 median without %.4f (%s), with %.4f (%s)"
          % (args.loop, args.rtt, args.attack, med(j1["without"]),
             ", ".join("%.4f" % x for x in j1["without"]), med(j1["with"]),
             ", ".join("%.4f" % x for x in j1["with"])))


if __name__ == "__main__":
    main()
