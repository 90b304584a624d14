#!/bin/bash
# Where a fleet's CPU goes: one controller serving `plant --fleet N --fleet-sockets 1` at
# T = 10 ms on loopback (as `bench fleet` runs them), and the cores each process used over
# 2 s of the steady state (user + system, from /proc/PID/stat), the samples per second the
# generator offered, its ticks' lateness and the controller's arrival-to-send p99.
# Usage: [FLEET_SOCKETS=K] scripts/fleet-cpu.sh [N ...]   (default: 500 1000 2000 5000,
# one socket and worker thread for the fleet; build with
# `cargo build --release -p plant -p controller` first)
set -euo pipefail
B="$(cd "$(dirname "$0")/.." && pwd)/target/release"
D=$(mktemp -d)
trap 'rm -rf "$D"' EXIT
TCK=$(getconf CLK_TCK)
cores() { # PID: "user sys" ticks
  awk '{print $14, $15}' "/proc/$1/stat"
}
echo "| N | offered (k samples/s) | controller cores (user + sys) | generator cores (user + sys) | generator tick late p99 | controller arrival-to-send p99 |"
echo "|---|---|---|---|---|---|"
for N in "${@:-500 1000 2000 5000}"; do
  for n in $N; do
    SECS=6
    RUST_LOG=warn "$B/controller" --listen 127.0.0.1:0 --max-sessions $((n + 16)) \
      --max-sessions-per-source $((n + 16)) --source-rate $((100 * (n + 16))) \
      --report-json "$D/c.json" >"$D/c.out" 2>&1 &
    CP=$!
    A=""
    for _ in $(seq 100); do
      A=$(grep -o "listening on [0-9.:]*" "$D/c.out" | awk '{print $3}' || true)
      [ -n "$A" ] && break
      sleep 0.05
    done
    ST=$((10000 / n)); [ "$ST" -lt 1 ] && ST=1
    "$B/plant" --controller "$A" --bind 127.0.0.1:0 --fleet "$n" --period 0.01 \
      --fleet-stagger-us "$ST" --max-time "$SECS" --fleet-sockets "${FLEET_SOCKETS:-1}" \
      --summary-json "$D/p.json" >"$D/p.out" 2>&1 &
    PP=$!
    sleep 2
    read -r cu0 cs0 < <(cores $CP); read -r pu0 ps0 < <(cores $PP)
    sleep 2
    read -r cu1 cs1 < <(cores $CP); read -r pu1 ps1 < <(cores $PP)
    wait $PP
    kill -INT $CP; wait $CP || true
    python3 - "$n" "$SECS" "$TCK" "$D" $((cu1 - cu0)) $((cs1 - cs0)) $((pu1 - pu0)) $((ps1 - ps0)) <<'EOF'
import json, sys
n, secs, tck, d = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
cu, cs, pu, ps = (int(x) / tck / 2.0 for x in sys.argv[5:9])
p = json.load(open(f"{d}/p.json"))
c = json.load(open(f"{d}/c.json"))
a2s = c["arrival_to_send"]["p99"] * 1e6
print(f"| {n} | {p['samples'] / secs / 1e3:.1f} of {n / 10:.0f} | {cu + cs:.2f} ({cu:.2f} + {cs:.2f}) "
      f"| {pu + ps:.2f} ({pu:.2f} + {ps:.2f}) | {p['tick_late_p99_s'] * 1e3:.1f} ms | {a2s:.0f} us |")
EOF
  done
done
