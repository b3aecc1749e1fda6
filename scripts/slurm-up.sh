#!/usr/bin/env bash
# Starts a one-node Slurm "cluster" on 127.0.0.1 for grancool's Slurm tests
# (and for trying `grancool run --executor slurm` on one machine): munged
# with its own key, slurmctld and slurmd, everything under one folder.
#
#   scripts/slurm-up.sh [DIR]     # default DIR: /tmp/grancool-slurm
#   export SLURM_CONF=DIR/slurm.conf
#   ...
#   scripts/slurm-down.sh [DIR]
#
# Needs root and the Debian packages slurmctld slurmd slurm-client munge
# (installed here if missing, without starting their services).
set -euo pipefail
DIR="${1:-/tmp/grancool-slurm}"

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
  || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  # Keep the packages' scripts from starting the services.
  printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d
  chmod +x /usr/sbin/policy-rc.d
  trap 'rm -f /usr/sbin/policy-rc.d' EXIT
  for try in 1 2 3; do
    apt-get update -qq >/dev/null && apt-get install -y -qq slurmctld slurmd slurm-client munge >/dev/null && break
    sleep 10
  done
fi

if [ -f "$DIR/pids" ]; then
  "$(dirname "$0")/slurm-down.sh" "$DIR" || true
fi
rm -rf "$DIR"
mkdir -p "$DIR"/{munge/key,munge/run,state,spool,log}
chmod 700 "$DIR/munge/key"
chmod 755 "$DIR/munge/run"

mungekey --create --keyfile="$DIR/munge/key/munge.key" --force >/dev/null
chmod 600 "$DIR/munge/key/munge.key"
munged --key-file="$DIR/munge/key/munge.key" \
  --socket="$DIR/munge/run/munge.socket" \
  --pid-file="$DIR/munge/run/munged.pid" \
  --log-file="$DIR/log/munged.log" \
  --seed-file="$DIR/munge/run/munged.seed" --force
for _ in $(seq 50); do [ -s "$DIR/munge/run/munged.pid" ] && break; sleep 0.1; done

CPUS=$(nproc)
MEM_MB=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 2048 ))
cat > "$DIR/slurm.conf" <<CONF
ClusterName=grancool
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$DIR/munge/run/munge.socket
CredType=cred/munge
CommunicationParameters=NoCtldInAddrAny,NoInAddrAny
SlurmctldPort=26817
SlurmdPort=26818
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
SchedulerType=sched/backfill
SchedulerParameters=batch_sched_delay=0
DependencyParameters=kill_invalid_depend
JobCompType=jobcomp/filetxt
JobCompLoc=$DIR/log/jobcomp.txt
MinJobAge=600
MailProg=/bin/true
ReturnToService=2
KillWait=30
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=main Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF

export SLURM_CONF="$DIR/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF" -N localhost
for _ in $(seq 50); do
  [ -s "$DIR/slurmctld.pid" ] && [ -s "$DIR/slurmd.pid" ] && break
  sleep 0.1
done
{
  cat "$DIR/munge/run/munged.pid"
  cat "$DIR/slurmctld.pid"
  cat "$DIR/slurmd.pid"
} > "$DIR/pids"

# Up when the node is idle.
for _ in $(seq 150); do
  if timeout 5 sinfo -h -N -o %t 2>/dev/null | grep -q '^idle'; then
    echo "slurm up: export SLURM_CONF=$SLURM_CONF"
    exit 0
  fi
  sleep 0.2
done
echo "slurm-up: the node did not become idle; logs in $DIR/log" >&2
tail -n 20 "$DIR/log/slurmctld.log" "$DIR/log/slurmd.log" >&2 || true
exit 1
