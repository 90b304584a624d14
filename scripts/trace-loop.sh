#!/usr/bin/env bash
# Where one loop's latency goes: runs controller, netem-proxy (iSpace delays) and a plant
# fleet on loopback for a few seconds under the kernel's ftrace (scheduler, syscall and
# loopback-device events, CLOCK_MONOTONIC), then prints the median time of every stage of
# the loop from the proxy's release to the controller until the reply leaves the proxy for
# the plant (scripts/trace_stages.py). Needs root and tracefs (mounted here if missing).
# Tracing itself slows every event a little: compare stages with each other, not with
# `bench fidelity`. See docs/PERFORMANCE.md, "Where one loop's latency goes".
# Usage: scripts/trace-loop.sh [PLANTS] [SECS] [PERIOD]   (default 40 plants, 6 s, 0.01 s)
set -euo pipefail
cd "$(dirname "$0")/.."
plants=${1:-40}
secs=${2:-6}
period=${3:-0.01}
cargo build --release --quiet -p controller -p netem-proxy -p plant
T=/sys/kernel/tracing
[ -e $T/trace ] || mount -t tracefs nodev $T
out=out/trace-loop
mkdir -p "$out"
events="sched/sched_switch sched/sched_wakeup net/netif_rx net/net_dev_queue
  syscalls/sys_enter_sendmmsg syscalls/sys_exit_sendmmsg syscalls/sys_enter_sendto
  syscalls/sys_exit_recvmmsg syscalls/sys_exit_recvmsg syscalls/sys_exit_epoll_wait"
off() {
  echo 0 > $T/tracing_on
  for e in $events; do echo 0 > $T/events/$e/enable; done
}
trap off EXIT
echo 0 > $T/tracing_on
echo > $T/trace
echo mono > $T/trace_clock
echo 65536 > $T/buffer_size_kb
for e in $events; do echo 1 > $T/events/$e/enable; done
B=target/release
$B/controller --listen 127.0.0.1:0 > "$out/controller.log" 2>&1 &
ctrl=$!
until grep -q "listening on" "$out/controller.log"; do sleep 0.05; done
caddr=$(awk '/listening on/{print $3; exit}' "$out/controller.log")
$B/netem-proxy --listen 127.0.0.1:0 --upstream "$caddr" --rtt builtin:ispace --seed 11 \
  > "$out/proxy.log" 2>&1 &
proxy=$!
until grep -q "listening on" "$out/proxy.log"; do sleep 0.05; done
paddr=$(awk '/listening on/{print $3; exit}' "$out/proxy.log")
echo 1 > $T/tracing_on
RUST_LOG=warn $B/plant --controller "$paddr" --bind 127.0.0.1:0 --fleet "$plants" \
  --period "$period" --max-time "$secs" --summary-json "$out/fleet.json" > "$out/plant.log" 2>&1
echo 0 > $T/tracing_on
kill -TERM $proxy $ctrl
wait $proxy $ctrl || true
cat $T/trace > "$out/trace.txt"
python3 scripts/trace_stages.py "$out/trace.txt"
