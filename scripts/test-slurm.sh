#!/usr/bin/env bash
# The Slurm executor's tests against real daemons, in one command (root,
# Debian; installs slurmctld slurmd slurm-client munge if missing):
#   scripts/test-slurm.sh
set -euo pipefail
cd "$(dirname "$0")/.."
DIR="${GRANCOOL_SLURM_DIR:-/tmp/grancool-slurm}"
scripts/slurm-up.sh "$DIR"
trap 'scripts/slurm-down.sh "$DIR"' EXIT
export SLURM_CONF="$DIR/slurm.conf"
cargo test -p grancool-cli --test slurm -- --ignored --test-threads=1
