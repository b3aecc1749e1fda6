#!/usr/bin/env bash
# The engines side by side on one cooled state, through `grancool md`:
# simulated time per wall second of the stepped engine at the fixed step and
# at the adaptive step, and of the event engine at both, each run twice,
# interleaved, with the ratios against the stepped engine of the same round.
#
#   scripts/bench-engines.sh STATE.parquet [T_SPAN] [MU] [DT_MAX]
#
# STATE is a snapshot or final.parquet of a cooled run (its t is taken as
# the start); T_SPAN the simulated time of each run (default 10); MU the
# friction (default 0.1); DT_MAX the adaptive rule's longest step (default
# 0.002, paper-fast.yaml's). Uses target/debug/grancool (the README's build).
set -euo pipefail
cd "$(dirname "$0")/.."
state=${1:?usage: scripts/bench-engines.sh STATE.parquet [T_SPAN] [MU] [DT_MAX]}
span=${2:-10}
mu=${3:-0.1}
dt_max=${4:-0.002}
bin=target/debug/grancool
[ -x "$bin" ] || cargo build -p grancool-cli
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
run() { # name engine dtmax-args...
  local name=$1 engine=$2
  shift 2
  local out="$work/$name"
  rm -rf "$out"
  local t0 t1
  t0=$(date +%s.%N)
  "$bin" md --input "$state" --out "$out" --mu "$mu" --t-relax 0 --t-end "$span" \
    --snapshots-per-decade 0 --engine "$engine" "$@" >"$work/$name.log" 2>&1
  t1=$(date +%s.%N)
  python3 -c "import sys; a, b, s = map(float, sys.argv[1:]); print(f'{s / (b - a):.4f}')" \
    "$t0" "$t1" "$span"
}
printf '%-6s %14s %14s %14s %14s   %s\n' round stepped-fixed stepped-adapt event-fixed event-adapt \
  'ratios event/stepped (fixed, adaptive), event-adaptive/stepped-fixed'
for round in $(seq 1 "${ROUNDS:-2}"); do
  sf=$(run sf stepped)
  sa=$(run sa stepped --dt-max "$dt_max")
  ef=$(run ef event)
  ea=$(run ea event --dt-max "$dt_max")
  python3 - "$round" "$sf" "$sa" "$ef" "$ea" <<'EOF'
import sys
r, sf, sa, ef, ea = sys.argv[1], *map(float, sys.argv[2:])
print(f"{r:<6} {sf:>14.4f} {sa:>14.4f} {ef:>14.4f} {ea:>14.4f}   "
      f"{ef / sf:.2f}x, {ea / sa:.2f}x, {ea / sf:.2f}x")
EOF
done
echo "(simulated time units per wall second, $span time units each, mu $mu, dt_max $dt_max, from $state)"
grep -h "engine " "$work"/ea.log || true
