#!/bin/bash
# Compare two `ispace` binaries' virtual-time results key by key:
#   scripts/same_results.sh OLD_ISPACE NEW_ISPACE [OUT]
# Runs `ispace sim` (default; --middleware stream; --middleware gsm+ --extra-delay 0.35;
# each also with --loop stop-and-wait; --path turn90; --path halfcircle --middleware srpt
# --extra-delay 0.2) with both and compares every key of each summary.json (but wall_s,
# speedup, out_dir and the recording's sizes) and each trajectory.csv byte for byte.
# Exit status 1 on any difference.
set -euo pipefail
old=$1 new=$2 out=${3:-$(mktemp -d)}
runs=(
  ""
  "--middleware stream"
  "--middleware gsm+ --extra-delay 0.35"
  "--loop stop-and-wait"
  "--middleware stream --loop stop-and-wait"
  "--middleware gsm+ --extra-delay 0.35 --loop stop-and-wait"
  "--path turn90"
  "--path halfcircle --middleware srpt --extra-delay 0.2"
)
for side in old new; do
  bin=${!side}
  for i in "${!runs[@]}"; do
    # shellcheck disable=SC2086
    "$bin" sim ${runs[$i]} --out "$out/$side/run$i" > /dev/null
  done
done
python3 - "$out" "${#runs[@]}" <<'PY'
import filecmp, json, sys
out, n = sys.argv[1], int(sys.argv[2])
skip = {"wall_s", "speedup", "out_dir", "recording"}
def flat(v, p=""):
    if isinstance(v, dict):
        for k, x in v.items():
            if k not in skip:
                yield from flat(x, f"{p}/{k}")
    elif isinstance(v, list):
        for i, x in enumerate(v):
            yield from flat(x, f"{p}[{i}]")
    else:
        yield p, v
diffs = keys = 0
for i in range(n):
    a, b = (dict(flat(json.load(open(f"{out}/{s}/run{i}/summary.json")))) for s in ("old", "new"))
    keys += len(a)
    for k in sorted(set(a) | set(b)):
        if a.get(k, "<missing>") != b.get(k, "<missing>") or type(a.get(k)) != type(b.get(k)):
            print(f"run{i} {k}: {a.get(k, '<missing>')!r} != {b.get(k, '<missing>')!r}")
            diffs += 1
    if not filecmp.cmp(f"{out}/old/run{i}/trajectory.csv", f"{out}/new/run{i}/trajectory.csv", shallow=False):
        print(f"run{i}: trajectory.csv differs")
        diffs += 1
print(f"{diffs} differences over {keys} keys and {n} trajectories ({out})")
sys.exit(1 if diffs else 0)
PY
