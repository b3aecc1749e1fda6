#!/usr/bin/env bash
# Issue #38's late-stage speed: `grancool md` from one cooled state, one
# thread a run, in turn, ROUNDS times: the event engine with exact
# collisions at the adaptive step (dt_max 0.004) for T and 2T time units,
# and the stepped engine at the paper's fixed dt 0.0005 for T/5 and 2T/5.
# Prints each run's wall time and collisions (thermo's count), then per
# round the ratio of simulated time per wall second, whole commands and
# marginal (the longer run less the shorter: reading the state and
# building the engine drop out), and the exact runs' marginal time a
# collision.
#
#   scripts/late-vs-stepped.sh STATE.parquet [T] [ROUNDS] [MU]
#
# Make the state as the issue names it: `grancool init --n 400000 --seed 1
# --out init.parquet`, then `grancool md --input init.parquet --out md300
# --mu 0.1 --t-relax 50 --t-end 300` (add `--collisions exact` to make it
# faster), and pass md300/final.parquet. T defaults to 10, ROUNDS to 3, MU
# to 0.1. GRANCOOL picks the build (default target/debug/grancool, the
# README's); EXTRA adds flags to the exact runs (e.g. "--skin 0.4").
set -euo pipefail
snap=$1 span=${2:-10} rounds=${3:-3} mu=${4:-0.1}
bin=${GRANCOOL:-target/debug/grancool}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
run() { # label t flags...
  local label=$1 t=$2
  shift 2
  rm -rf "$tmp/out"
  RAYON_NUM_THREADS=1 /usr/bin/time -f %e -o "$tmp/wall" "$bin" md --input "$snap" --mu "$mu" \
    --t-relax 0 --t-end "$t" --out "$tmp/out" "$@" >/dev/null 2>&1
  local w
  w=$(cat "$tmp/wall")
  local c
  c=$(python3 -c "import pyarrow.parquet as pq; c = pq.read_table('$tmp/out/thermo.parquet').column('collisions'); print(c[-1].as_py() - c[0].as_py())")
  printf '%s\t%s\t%s\t%s\t%s\n' "$r" "$label" "$t" "$w" "$c" | tee -a "$tmp/rows.tsv"
}
short=$(python3 -c "print($span / 5)")
for r in $(seq "$rounds"); do
  # shellcheck disable=SC2086
  run exact "$span" --engine event --collisions exact --dt-max 0.004 ${EXTRA:-}
  # shellcheck disable=SC2086
  run exact "$(python3 -c "print(2 * $span)")" --engine event --collisions exact --dt-max 0.004 ${EXTRA:-}
  run stepped "$short" --engine stepped
  run stepped "$(python3 -c "print(2 * $short)")" --engine stepped
done
python3 - "$tmp/rows.tsv" <<'EOF'
import sys
from collections import defaultdict
runs = defaultdict(list)
for line in open(sys.argv[1]):
    r, label, t, w, c = line.split("\t")
    runs[(r, label)].append((float(t), float(w), int(c)))
print("| round | exact / stepped, whole | exact / stepped, marginal | exact, marginal µs a collision |")
print("|---|---|---|---|")
for r in sorted({k[0] for k in runs}, key=int):
    (te, we, ce), (te2, we2, ce2) = sorted(runs[(r, "exact")])
    (ts, ws, _), (ts2, ws2, _) = sorted(runs[(r, "stepped")])
    whole = (te / we) / (ts / ws)
    marginal = ((te2 - te) / (we2 - we)) / ((ts2 - ts) / (ws2 - ws))
    per = (we2 - we) / (ce2 - ce) * 1e6
    print(f"| {r} | {whole:.1f}x | {marginal:.1f}x | {per:.1f} |")
EOF
