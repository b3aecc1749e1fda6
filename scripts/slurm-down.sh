#!/usr/bin/env bash
# Stops what scripts/slurm-up.sh started, by the PIDs it saved (never by
# name: other Slurm daemons on the machine are not ours).
set -uo pipefail
DIR="${1:-/tmp/grancool-slurm}"
[ -f "$DIR/pids" ] || { echo "slurm-down: no $DIR/pids: nothing to stop"; exit 0; }
mapfile -t PIDS < "$DIR/pids"
# slurmd and slurmctld first, munged last.
for pid in $(printf '%s\n' "${PIDS[@]}" | tac); do
  kill "$pid" 2>/dev/null || true
done
# Exited daemons can linger as zombies here: look at the state, not kill -0.
alive() { local s; s=$(ps -o stat= -p "$1" 2>/dev/null) || return 1; [[ "$s" != Z* ]]; }
for _ in $(seq 100); do
  any=0
  for pid in "${PIDS[@]}"; do alive "$pid" && any=1; done
  [ "$any" = 0 ] && break
  sleep 0.1
done
for pid in "${PIDS[@]}"; do alive "$pid" && kill -9 "$pid" 2>/dev/null; done
rm -f "$DIR/pids"
echo "slurm down"
