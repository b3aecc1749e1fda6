#!/bin/bash
# The late stage's engines from one cooled snapshot, whole commands, in
# turn, ROUNDS times: `grancool edmd` (no global step, exact contacts)
# against `grancool md` with the event engine (exact and stepped contacts)
# and the stepped engine, all at the fixed dt 0.0005, for TIME time units.
# Prints the wall time of each command (GNU time) and edmd's counts.
# Usage: scripts/late-bench.sh SNAPSHOT MU TIME [ROUNDS]
set -euo pipefail
snap=$1 mu=$2 time=$3 rounds=${4:-3}
bin=${GRANCOOL:-target/release/grancool}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
wall() { /usr/bin/time -f %e "$@" 2>&1 >/dev/null | tail -1; }
for r in $(seq "$rounds"); do
  a=$(wall "$bin" edmd --input "$snap" --mu "$mu" --time "$time")
  b=$(wall "$bin" md --input "$snap" --mu "$mu" --t-relax 0 --t-end "$time" --dt 0.0005 --engine event --collisions exact --out "$tmp/e$r")
  c=$(wall "$bin" md --input "$snap" --mu "$mu" --t-relax 0 --t-end "$time" --dt 0.0005 --engine event --out "$tmp/s$r")
  d=$(wall "$bin" md --input "$snap" --mu "$mu" --t-relax 0 --t-end "$time" --dt 0.0005 --engine stepped --out "$tmp/f$r")
  echo "round $r wall s: edmd $a  event-exact $b  event-stepped-contacts $c  stepped $d  ratios event-exact/edmd $(echo "$b / $a" | bc -l | cut -c1-5) stepped/edmd $(echo "$d / $a" | bc -l | cut -c1-5)"
done
"$bin" edmd --input "$snap" --mu "$mu" --time "$time" | tail -2
