#!/usr/bin/env bash
# Rust NMPC vs CasADi + IPOPT on the same NLP, side by side in one run.
# Usage: bench/compare/platoon/run.sh [K ...]   (default: 4 8), from the repository root.
# Creates bench/compare/.venv (git-ignored) with casadi + numpy on first use.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source scripts/env.sh
VENV=bench/compare/.venv
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import casadi, numpy" 2>/dev/null; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q casadi numpy
fi
# The example writes the same files as `rsma-iov platoon simulate` and builds only rsma-platoon.
cargo build --release -q -p rsma-platoon --example closed_loop
OUT=out/compare/platoon
mkdir -p "$OUT"
: > "$OUT/results.jsonl"
ks=("$@")
[ ${#ks[@]} -eq 0 ] && ks=(4 8)
for k in "${ks[@]}"; do
  for s in s1 s2; do
    for solver in open ipopt; do
      target/release/examples/closed_loop "$s" "$k" "$solver" dry 20 "$OUT/${s}_k${k}_${solver}"
    done
    # CasADi runs right after the Rust runs of the same case, so load conditions match.
    "$VENV/bin/python" bench/compare/platoon/compare.py --rust-out "$OUT/${s}_k${k}_open" \
      --rust-out "$OUT/${s}_k${k}_ipopt" --scenario "$s" --vehicles "$k" --json "$OUT/results.jsonl" > /dev/null
  done
done
"$VENV/bin/python" - "$OUT/results.jsonl" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print(f"{'case':10} {'rust':6} {'rust med/p95/max ms':>24} {'casadi med/p95/max ms':>26} {'ratio':>7} {'J rust':>10} {'J casadi':>10}")
for r in rows:
    a, b = r["rust_cpu_ms"], r["casadi_ipopt_cpu_ms"]
    print(f"{r['scenario']} K={r['vehicles']:<4} {r['rust_backend']:6} {a['median']:7.2f} {a['p95']:7.2f} {a['max']:7.2f}   "
          f"{b['median']:7.2f} {b['p95']:7.2f} {b['max']:7.2f}   {r['median_ratio_casadi_over_rust']:6.1f}x "
          f"{r['closed_loop_cost_rust']:10.3f} {r['closed_loop_cost_casadi']:10.3f}")
PY
