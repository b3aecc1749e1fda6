#!/usr/bin/env bash
# grancool md beside a LAMMPS peer on the same snapshots, the same cores and
# the same hour, as ratios (#11): for each snapshot and each core count,
# `grancool md` (mu = MU or the snapshot's own, no relaxation, RAYON_NUM_THREADS = cores) and the
# peer with as many MPI ranks, in turn.
#
#   scripts/md-vs-lammps.sh PEER SNAP:STEPS[:MU]...
#
# PEER: a script taking `SNAPSHOT STEPS RANKS` that runs LAMMPS (pair_style
# table of the shell potential, fix nve, dt = 0.0005) on the snapshot and
# prints `particle_steps_per_s=X` last. GRANCOOL: the binary (default:
# target/debug/grancool, the README's build). MU (default 0, or the
# snapshot's own :MU) sets the friction of grancool's runs (LAMMPS has
# none), so a cooled state can run with its friction beside the T = 1 rows.
# ENGINES (default auto) lists the --engine modes to run beside each peer
# run, all at the fixed step dt = 0.0005: ENGINES="stepped event auto".
# ROUNDS (default 1) repeats the whole table back to back; with more than
# one, a summary follows: per snapshot, cores and engine the median and
# range of the ratio over the rounds, and grancool's two threads against
# one (the rates of one round) likewise, since one run moves by 20 %.
set -euo pipefail
PEER=$1; shift
G=${GRANCOOL:-$(cd "$(dirname "$0")/.." && pwd)/target/debug/grancool}
MU=${MU:-0}
# ENGINES: grancool's integrators to run beside each peer run (default auto).
ENGINES=${ENGINES:-auto}
ROUNDS=${ROUNDS:-1}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
printf '| round | snapshot | N | steps | mu | cores | engine | grancool md (M/s) | outputs | LAMMPS (M/s) | ratio |\n|---|---|---|---|---|---|---|---|---|---|---|\n'
for round in $(seq 1 "$ROUNDS"); do
for spec in "$@"; do
  IFS=: read -r snap steps mu <<<"$spec"
  mu=${mu:-$MU}
  N=$(python3 -c "import pyarrow.parquet as pq; print(pq.ParquetFile('$snap').metadata.num_rows)")
  for cores in 1 2; do
    t_end=$(python3 -c "print($steps * 0.0005)")
    # The peer once per snapshot and core count, then each engine beside it.
    l=$("$PEER" "$snap" "$steps" "$cores" 2>/dev/null | sed -n 's/^particle_steps_per_s=//p')
    lm=$(python3 -c "print(f'{$l / 1e6:.2f}')")
    for engine in $ENGINES; do
      out=$(RAYON_NUM_THREADS=$cores "$G" md --input "$snap" --out "$WORK/md-$cores-$steps" \
        --t-relax 0 --t-end "$t_end" --mu "$mu" --dt 0.0005 --snapshots-per-decade 1 \
        --engine "$engine" 2>&1 | grep '^md ')
      rm -rf "$WORK/md-$cores-$steps"
      g=$(echo "$out" | sed -n 's/.*(\([0-9.]*\) M particle-steps\/s.*/\1/p')
      o=$(echo "$out" | sed -n 's/.*outputs \([0-9.]*\) %.*/\1/p')
      r=$(python3 -c "print(f'{$g / ($l / 1e6):.2f}')")
      echo "| $round | $(basename "$snap") | $N | $steps | $mu | $cores | $engine | $g | $o % | $lm | $r |"
      printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$round" "$(basename "$snap")" "$steps" "$cores" "$engine" "$g" "$r" >>"$WORK/rows.tsv"
    done
  done
done
done
if [ "$ROUNDS" -gt 1 ]; then
  python3 - "$WORK/rows.tsv" <<'PY'
import collections, statistics, sys
ratio, rate = collections.defaultdict(list), {}
for line in open(sys.argv[1]):
    rnd, snap, steps, cores, engine, g, r = line.split("\t")
    ratio[(snap, steps, engine, cores)].append(float(r))
    rate[(rnd, snap, steps, engine, cores)] = float(g)
def show(xs):
    return f"{statistics.median(xs):.2f} ({min(xs):.2f}-{max(xs):.2f})"
print(f"\n{len({k[0] for k in rate})} rounds: median (range) over the rounds\n")
print("| snapshot | steps | engine | ratio, 1 core | ratio, 2 cores | grancool 2 threads / 1 |")
print("|---|---|---|---|---|---|")
for snap, steps, engine in dict.fromkeys(k[:3] for k in ratio):
    one, two = ratio[(snap, steps, engine, "1")], ratio[(snap, steps, engine, "2")]
    scale = [rate[(r, snap, steps, engine, "2")] / rate[(r, snap, steps, engine, "1")]
             for r in sorted({k[0] for k in rate})]
    print(f"| {snap} | {steps} | {engine} | {show(one)} | {show(two)} | {show(scale)} |")
PY
fi
