#!/usr/bin/env bash
# Runs the dissertation's Set A (and A + 0.35 s) over real UDP with `ispace run` and prints a
# markdown table beside the published values (dissertation Chapter V;
# docs/RESULTS.md). Real time: about 7 minutes; virtual time (`sim`): well under a second.
# Usage: scripts/set-a.sh [run|sim] [SEED] [LOOP]   (outputs in out/set-a-<mode>-<seed>-<loop>/)
# `run` is real processes over real UDP in real time; `sim` the same cores in virtual time.
# LOOP is `periodic` (the runtime's default, the loop of the dissertation's Set A) or
# `stop-and-wait` (docs/RESULTS.md, "Which loop is the dissertation's").
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-run}
seed=${2:-1}
loop=${3:-periodic}
cargo build --release --quiet --workspace --bins
out=out/set-a-$mode-$seed-$loop
mkdir -p "$out"
run() { # name, args...
  local name=$1; shift
  target/release/ispace "$mode" --quiet --seed "$seed" --loop "$loop" --out "$out/$name" "$@" >/dev/null
  echo "$name" >&2
}
run a-nodelay      --rtt none --middleware none
run a-delay-none   --rtt builtin:ispace --middleware none
run a-delay-gsm    --rtt builtin:ispace --middleware gsm
run a35-delay-none --rtt builtin:ispace --middleware none --extra-delay 0.35
run a35-delay-gsm  --rtt builtin:ispace --middleware gsm  --extra-delay 0.35
python3 - "$out" "$mode" <<'PY'
import json, sys, os
out, mode = sys.argv[1], sys.argv[2]
pub = {
 "a-nodelay": ("A: no delay, no GSM", 0.0564, 18.3654, 1.00),
 "a-delay-none": ("A: iSpace delay, no GSM", 0.6022, 28.7812, 6.12),
 "a-delay-gsm": ("A: iSpace delay, GSM (2-D)", 0.0746, 21.1533, 1.24),
 "a35-delay-none": ("A+0.35 s: delay, no GSM", 10.4125, 141.7000, 96.16),
 "a35-delay-gsm": ("A+0.35 s: delay, GSM", 0.2038, 46.6640, 3.08),
}
print("| run | J1 | J2 (s) | J | RTT mean / p50 / p99 / min / max (ms) | reached | published J1 / J2 / J |")
print("|---|---|---|---|---|---|---|")
for k, (label, j1, j2, j) in pub.items():
    s = json.load(open(os.path.join(out, k, "summary.json")))
    if k == "a-nodelay":
        # The weights are normalised on the virtual-time no-delay run (and the dissertation's
        # on its own): that J is 1 by construction; in real time it is a measurement.
        label += (" (J = 1 by construction: the weights are normalised on this run)" if mode == "sim"
                  else " (weights normalised on its virtual-time run; published J = 1 by construction)")
    rtt = " / ".join(f"{s[x]*1e3:.1f}" for x in ("rtt_mean_s","rtt_p50_s","rtt_p99_s","rtt_min_s","rtt_max_s"))
    print(f"| {label} | {s['j1']:.4f} | {s['j2']:.2f} | {s['j']:.2f} | {rtt} | {s['reached_goal']} | {j1} / {j2} / {j} |")
PY
