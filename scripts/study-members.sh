#!/bin/bash
# Copies each finished member's small tables of a study's data folder into
# docs/study/<name>/members/mu<mu>-seed<seed>/ (a grid variant, `run --set
# grid.m=M`, into docs/study/<name>/grid-mM/): the correlate stage's
# lengths.parquet (every length at every snapshot, schema lengths/3 of
# docs/schemas.md) with its manifest (the member's full provenance: every
# parameter, the crate versions, the file hashes) and the md stage's
# manifest (its wall time and the engine's counters) and cost record
# (md-cost.csv: wall time and collisions to each snapshot, docs/schemas.md). A lost machine then
# costs only the members not yet copied. Usage:
#   scripts/study-members.sh /work/grancool-data/paper-study docs/study/paper-study
set -euo pipefail
data=${1:?data folder}; out=${2:?docs folder}
n=0
for m in "$data"/cache/correlate/*/manifest.txt; do
  dir=$(dirname "$m")
  [ -f "$dir/lengths.parquet" ] || continue
  grep -q '^end ' "$m" || continue
  mu=$(sed -n 's/^param ensemble.mu=//p' "$m")
  seed=$(sed -n 's/^param ensemble.seeds=//p' "$m")
  grid=$(sed -n 's/^param grid.m=//p' "$m")
  # The pipeline's own grid (64) under members/, a variant's apart.
  sub=members
  [ -n "$grid" ] && [ "$grid" != 64 ] && sub="grid-m$grid"
  dest="$out/$sub/mu$mu-seed$seed"
  mkdir -p "$dest"
  cp "$dir/lengths.parquet" "$dest/lengths.parquet.tmp" && mv "$dest/lengths.parquet.tmp" "$dest/lengths.parquet"
  cp "$m" "$dest/correlate-manifest.txt"
  # The md entry of this member: the one with the same mu and seed, done
  # (not beside a grid variant: its md is the pipeline's, counted there).
  [ "$sub" = members ] || { n=$((n + 1)); continue; }
  for mm in "$data"/cache/md/*/manifest.txt; do
    if grep -qx "param ensemble.mu=$mu" "$mm" && grep -qx "param ensemble.seeds=$seed" "$mm" \
       && [ -f "$(dirname "$mm")/md.done" ]; then
      cp "$mm" "$dest/md-manifest.txt"
      # The md cost record (wall time and collisions to each snapshot), where
      # the member's md made one.
      [ -f "$(dirname "$mm")/cost.csv" ] && cp "$(dirname "$mm")/cost.csv" "$dest/md-cost.csv"
    fi
  done
  n=$((n + 1))
done
echo "$n tables copied under $out"
