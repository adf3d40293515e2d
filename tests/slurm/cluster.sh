#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, from Debian's packages, for the
# tests and benchmarks of `bench sweep --executor slurm` (docs/slurm.md).
#
#   tests/slurm/cluster.sh up      install (if missing) and start munged, slurmctld, slurmd;
#                                  wait until the node is idle; print the env to use
#   tests/slurm/cluster.sh down    cancel every job, `scontrol shutdown`, stop munged (by PID)
#   tests/slurm/cluster.sh status  sinfo of the running cluster
#   tests/slurm/cluster.sh env     print `export SLURM_CONF=…` for this cluster
#
# Everything lives in $HILBENCH_SLURM_DIR (default /tmp/hilbench-slurm): slurm.conf,
# state and spool folders, logs, PID files. /etc/slurm is not touched: clients find the
# cluster through SLURM_CONF=$HILBENCH_SLURM_DIR/slurm.conf. Both subcommands are
# idempotent (`up` on a running cluster only checks it; `down` on a stopped one does
# nothing). Needs root (the daemons run as root; munged as the munge user).
set -euo pipefail
D="${HILBENCH_SLURM_DIR:-/tmp/hilbench-slurm}"
CONF="$D/slurm.conf"
export SLURM_CONF="$CONF"
HOST="$(hostname -s)"
log() { echo "slurm-cluster: $*" >&2; }
die() { log "error: $*"; exit 1; }

alive() { [ -f "$1" ] && kill -0 "$(cat "$1" 2>/dev/null)" 2>/dev/null; }

install_pkgs() {
  local missing=()
  for p in slurmctld slurmd slurm-client munge; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    log "installing ${missing[*]}"
    apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null 2>&1 || die "apt-get install ${missing[*]} failed"
  fi
}

write_conf() {
  local cpus mem_mb
  cpus="$(nproc)"
  # RealMemory: half the machine's memory, at most 4 GiB (jobs ask for none; the node
  # must only not be drained for reporting less than configured).
  mem_mb=$(( $(awk '/MemTotal/ {print int($2/1024)}' /proc/meminfo) / 2 ))
  [ "$mem_mb" -gt 4096 ] && mem_mb=4096
  mkdir -p "$D/state" "$D/spool"
  cat > "$CONF" <<CONF
# Written by tests/slurm/cluster.sh: one node, no accounting, no cgroups.
ClusterName=hilbench
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/slurmctld.log
SlurmdLogFile=$D/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
# Finished jobs stay visible to scontrol/squeue for an hour: without accounting
# (no sacct) that is where the bench reads each array task's final state.
MinJobAge=3600
MaxArraySize=100001
MaxJobCount=200000
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
}

start_munge() {
  if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    return 0  # a munged already answers (ours or the system's)
  fi
  mkdir -p /run/munge /var/lib/munge /var/log/munge
  chown munge:munge /run/munge /var/lib/munge /var/log/munge
  chmod 0755 /run/munge
  [ -f /etc/munge/munge.key ] || die "/etc/munge/munge.key missing (reinstall the munge package)"
  # The PID file in a folder the munge user may write (munged drops no privileges).
  mkdir -p "$D/munge"
  chown munge:munge "$D/munge"
  runuser -u munge -- /usr/sbin/munged --pid-file="$D/munge/munged.pid" --force
  for _ in $(seq 50); do
    munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && return 0
    sleep 0.1
  done
  die "munged does not answer (tried: runuser -u munge -- /usr/sbin/munged)"
}

node_state() { sinfo -h -n "$HOST" -o '%T' 2>/dev/null | head -n1; }

up() {
  [ "$(id -u)" -eq 0 ] || die "run as root (the daemons need it)"
  install_pkgs
  mkdir -p "$D"
  chmod 0755 "$D"
  write_conf
  start_munge
  if ! alive "$D/slurmctld.pid"; then
    /usr/sbin/slurmctld -f "$CONF"
  fi
  for _ in $(seq 100); do scontrol ping >/dev/null 2>&1 && break; sleep 0.1; done
  scontrol ping >/dev/null 2>&1 || die "slurmctld does not answer scontrol ping (log: $D/slurmctld.log)"
  if ! alive "$D/slurmd.pid"; then
    /usr/sbin/slurmd -f "$CONF"
  fi
  local s=""
  for _ in $(seq 200); do
    s="$(node_state)"
    case "$s" in idle*|mixed*|allocated*) break ;; esac
    sleep 0.1
  done
  case "$s" in
    idle*|mixed*|allocated*) ;;
    *) die "node $HOST is '${s:-unknown}', not idle (logs: $D/slurmd.log, $D/slurmctld.log)" ;;
  esac
  log "up: node $HOST $s, $(nproc) CPUs; use: export SLURM_CONF=$CONF"
  echo "export SLURM_CONF=$CONF"
}

down() {
  if [ -f "$CONF" ] && scontrol ping >/dev/null 2>&1; then
    # Cancel first: a step daemon (slurmstepd) of a running job outlives `scontrol shutdown`.
    scancel --full --quiet --user="$(id -un)" 2>/dev/null || true
    for _ in $(seq 50); do
      [ -z "$(squeue -h -t RUNNING,COMPLETING,PENDING -o %i 2>/dev/null)" ] && break
      sleep 0.1
    done
    scontrol shutdown >/dev/null 2>&1 || true
  fi
  for f in slurmd slurmctld; do
    for _ in $(seq 50); do alive "$D/$f.pid" || break; sleep 0.1; done
    if alive "$D/$f.pid"; then
      log "$f did not stop after scontrol shutdown: SIGTERM to PID $(cat "$D/$f.pid")"
      kill "$(cat "$D/$f.pid")" 2>/dev/null || true
    fi
  done
  # munged only if this script started it (its PID file is ours).
  if alive "$D/munge/munged.pid"; then
    kill "$(cat "$D/munge/munged.pid")" 2>/dev/null || true
    for _ in $(seq 50); do alive "$D/munge/munged.pid" || break; sleep 0.1; done
  fi
  rm -rf "$D"
  log "down"
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  status) sinfo; squeue ;;
  env) echo "export SLURM_CONF=$CONF" ;;
  *) echo "usage: $0 up|down|status|env" >&2; exit 2 ;;
esac
