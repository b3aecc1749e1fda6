#!/usr/bin/env bash
# Copies what a study pipeline published into docs/study/<name>/: the small
# result tables (scaling, lengths_mean, and the thermo means over seeds, by
# polars queries through `grancool query`; the per-run lengths too, for the
# grid check), the report page and its figures.
# The study's data stay in the pipeline's data folder; this rebuilds only the
# committed copies.
#   scripts/study-publish.sh pipelines/paper-long.yaml [pipelines/...]
# GRANCOOL (default target/debug/grancool) picks the binary.
set -euo pipefail
cd "$(dirname "$0")/.."
G="${GRANCOOL:-target/debug/grancool}"
for p in "$@"; do
  name=$(basename "$p" .yaml)
  out="docs/study/$name"
  mkdir -p "$out"
  "$G" query "$p" "SELECT * FROM scaling" --out "$out/scaling.parquet" -q
  "$G" query "$p" "SELECT * FROM lengths_mean ORDER BY mu, t" --out "$out/lengths_mean.parquet" -q
  "$G" query "$p" "SELECT * FROM lengths ORDER BY mu, seed, t" --out "$out/lengths.parquet" -q
  # One row a time unit (2000 base steps of 0.0005), averaged over the seeds.
  "$G" query "$p" "SELECT mu, t, COUNT(*) AS n_runs, AVG(temperature) AS temperature_mean, \
    AVG(kurtosis) AS kurtosis_mean, AVG(contacts) AS contacts_mean, AVG(residual) AS residual_mean, \
    MAX(n_steps) AS n_steps_max, AVG(event_steps) AS event_steps_mean FROM thermo \
    WHERE step % 2000 = 0 GROUP BY mu, t ORDER BY mu, t" --out "$out/thermo_mean.parquet" -q
  # `report` redraws from the pipeline file's entries; a run with --set
  # (box8 to t = 1000) has its own, written by that run: take that one.
  report=$("$G" report "$p" 2>/dev/null | sed -n 's/^report: \(.*\)\/report.md .*/\1/p') \
    || report="$(dirname "$p")/$(sed -n 's/^data: //p' "$p")/results/$name/report"
  [ -d "$report" ] || { echo "study-publish: no report folder for $p ($report)" >&2; exit 1; }
  rm -rf "$out/report"
  mkdir -p "$out/report"
  # Files above 1.5 MB (the SVGs of the per-run thermo charts) stay in the
  # data folder; their PNGs are committed.
  find "$report" -maxdepth 1 -type f -size -1536k -exec cp {} "$out/report/" \;
  echo "$p -> $out ($(du -sh "$out" | cut -f1))"
done
