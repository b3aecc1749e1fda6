#!/usr/bin/env bash
# The engines side by side on one cooled state, through `grancool md`:
# simulated time per wall second of the stepped engine at the fixed step and
# at the adaptive step of md 0.4 (n_c 24, dt_max 0.002: issue #25's
# baseline), and of the event engine at the adaptive step of the current
# defaults (n_c 12, dt_max 0.004), alone on all threads and as two runs at
# once on one thread each (two members, `grancool run --jobs 2`), each
# configuration once per round, interleaved, with the ratios of the round.
#
#   scripts/bench-engines.sh STATE.parquet [T_SPAN] [MU]
#
# STATE is a snapshot or final.parquet of a cooled run (its t is taken as
# the start); T_SPAN the simulated time of the event runs (default 20; the
# stepped runs take a fifth (fixed) and half (adaptive) of it, as they are
# slower); MU the friction (default 0.1). Uses target/debug/grancool (the
# README's build); BASELINE=path/to/grancool runs the stepped columns with
# another build (for example md 0.3.1's, the code issue #25 set its targets
# against, or md 0.4's, the scheme before the corrections).
set -euo pipefail
cd "$(dirname "$0")/.."
state=${1:?usage: scripts/bench-engines.sh STATE.parquet [T_SPAN] [MU]}
span=${2:-20}
mu=${3:-0.1}
bin=target/debug/grancool
[ -x "$bin" ] || cargo build -p grancool-cli
base=${BASELINE:-$bin}
# Builds from before the event engine (issue #25's baseline, md 0.3.1) have
# only the stepped engine and no --engine flag.
stepped=(--engine stepped)
[[ $("$base" md --help) == *--engine* ]] || stepped=()
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
md() { # name binary span args...
  local name=$1 b=$2 s=$3
  shift 3
  rm -rf "$work/$name"
  "$b" md --input "$state" --out "$work/$name" --mu "$mu" --t-relax 0 --t-end "$s" \
    --snapshots-per-decade 0 "$@" >"$work/$name.log" 2>&1
}
rate() { # span start end
  python3 -c "import sys; s, a, b = map(float, sys.argv[1:]); print(f'{s / (b - a):.4f}')" "$@"
}
run() { # name binary span args...: time units per second
  local t0 t1 s=$3
  t0=$(date +%s.%N)
  md "$@"
  t1=$(date +%s.%N)
  rate "$s" "$t0" "$t1"
}
new=(--engine event --dt-max 0.004 --dt-steps-per-contact 12)
printf '%-6s %14s %14s %14s %14s   %s\n' round stepped-fixed stepped-adapt event event-pair \
  'ratios event / stepped (adaptive, fixed), pair / stepped (adaptive, fixed)'
for round in $(seq 1 "${ROUNDS:-2}"); do
  sf=$(run sf "$base" "$(python3 -c "print($span / 5)")" "${stepped[@]}")
  sa=$(run sa "$base" "$(python3 -c "print($span / 2)")" "${stepped[@]}" \
    --dt-max 0.002 --dt-steps-per-contact 24)
  ea=$(run ea "$bin" "$span" "${new[@]}")
  t0=$(date +%s.%N)
  RAYON_NUM_THREADS=1 md pa "$bin" "$span" "${new[@]}" &
  RAYON_NUM_THREADS=1 md pb "$bin" "$span" "${new[@]}" &
  wait
  t1=$(date +%s.%N)
  ep=$(rate "$(python3 -c "print(2 * $span)")" "$t0" "$t1")
  python3 - "$round" "$sf" "$sa" "$ea" "$ep" <<'PY'
import sys
r, sf, sa, ea, ep = sys.argv[1], *map(float, sys.argv[2:])
print(f"{r:<6} {sf:>14.4f} {sa:>14.4f} {ea:>14.4f} {ep:>14.4f}   "
      f"{ea / sa:.2f}x, {ea / sf:.2f}x, {ep / sa:.2f}x, {ep / sf:.2f}x")
PY
done
echo "(simulated time units per wall second, mu $mu, from $state; event runs $span time units each)"
