#!/usr/bin/env bash
# A private single-node Slurm (and its MUNGE) on this machine, for tests/it/slurm.rs:
#
#   tests/slurm/local-slurm.sh install    # slurmctld, slurmd, slurm-client, munge if missing (root)
#   tests/slurm/local-slurm.sh start DIR CTLD_PORT SLURMD_PORT   # then SLURM_CONF=DIR/slurm.conf
#   tests/slurm/local-slurm.sh stop DIR
#
# Everything the daemons keep (config, MUNGE key and socket, state, spool, logs, pid files)
# lives under DIR, they listen on 127.0.0.1 at the given ports, and `stop` ends only the
# processes whose pid files are in DIR, so it does not meet a system Slurm or another test's.
# `start` exits 77 when this machine cannot run the daemons (not root, packages missing):
# the caller skips rather than fails. No accounting, no cgroups: ProctrackType=proctrack/linuxproc,
# TaskPlugin=task/none, SlurmUser=root.
set -euo pipefail
export PATH=$PATH:/usr/sbin:/sbin # the daemons, also where root's PATH lacks them

have_all() { command -v munged >/dev/null && command -v slurmctld >/dev/null \
  && command -v slurmd >/dev/null && command -v sbatch >/dev/null; }

install() {
  have_all && return 0
  [ "$(id -u)" = 0 ] || { echo "local-slurm: installing needs root" >&2; return 77; }
  command -v apt-get >/dev/null || { echo "local-slurm: no apt-get to install slurm-wlm" >&2; return 77; }
  export DEBIAN_FRONTEND=noninteractive
  local log
  log=$( { apt-get update -qq && apt-get install -y -qq --no-install-recommends \
    slurmctld slurmd slurm-client munge; } 2>&1) || { echo "$log" >&2; return 1; }
}

write_conf() {
  local dir=$1 ctld=$2 slurmd=$3 host cpus
  host=$(hostname -s)
  cpus=$(nproc)
  # Daemons bind only the addresses named here (NoInAddrAny, NoCtldInAddrAny); the scheduler
  # looks every second, so a small array is not held up; finished jobs stay visible to
  # `scontrol show job` for MinJobAge seconds (there is no accounting to ask).
  cat >"$dir/slurm.conf" <<EOF
ClusterName=uamtest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld
SlurmdPort=$slurmd
CommunicationParameters=NoCtldInAddrAny,NoInAddrAny
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SchedulerParameters=bf_interval=1,sched_interval=1
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
ReturnToService=2
MailProg=/bin/true
MinJobAge=300
NodeName=$host NodeAddr=127.0.0.1 NodeHostname=$host CPUs=$cpus State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

# Waits up to $2 tenths of a second for command $1 to succeed.
wait_for() {
  local i
  for ((i = 0; i < $2; i++)); do
    eval "$1" >/dev/null 2>&1 && return 0
    sleep 0.1
  done
  return 1
}

start() {
  local dir=$1 ctld=$2 slurmd=$3
  [ "$(id -u)" = 0 ] || { echo "local-slurm: the daemons need root" >&2; exit 77; }
  have_all || { echo "local-slurm: slurm-wlm or munge is not installed ($0 install)" >&2; exit 77; }
  mkdir -p "$dir"/{munge,state,spool,run,log}
  chmod 700 "$dir/munge"
  dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
  chmod 400 "$dir/munge/munge.key"
  write_conf "$dir" "$ctld" "$slurmd"
  export SLURM_CONF=$dir/slurm.conf
  # --force: the key and socket live under a temporary folder, which munged distrusts.
  munged --force --socket="$dir/munge/munge.socket" --key-file="$dir/munge/munge.key" \
    --pid-file="$dir/run/munged.pid" --log-file="$dir/log/munged.log" \
    --seed-file="$dir/munge/munge.seed"
  wait_for "munge -S '$dir/munge/munge.socket' -n </dev/null" 100 \
    || { echo "local-slurm: munged did not answer in 10 s" >&2; exit 1; }
  slurmctld
  wait_for "scontrol ping | grep -q UP" 300 \
    || { echo "local-slurm: slurmctld did not answer in 30 s" >&2; tail -5 "$dir/log/slurmctld.log" >&2; exit 1; }
  slurmd -N "$(hostname -s)"
  wait_for "sinfo -h -N -o %t | grep -qx idle" 600 \
    || { echo "local-slurm: the node was not idle in 60 s" >&2; tail -5 "$dir/log/slurmd.log" >&2; exit 1; }
  echo "SLURM_CONF=$SLURM_CONF"
}

# Cancels what is still queued or running (a failed test's jobs), then ends the daemons of
# DIR by their pid files (TERM, then KILL after 10 s).
stop() {
  local dir=$1 name pid i
  export SLURM_CONF=$dir/slurm.conf
  if timeout 10 scancel --quiet --full --user=root 2>/dev/null; then
    wait_for '[ -z "$(timeout 5 squeue -h)" ]' 100 || true
  fi
  for name in slurmd slurmctld munged; do
    pid=$(cat "$dir/run/$name.pid" 2>/dev/null) || continue
    kill -TERM "$pid" 2>/dev/null || continue
    for ((i = 0; i < 100; i++)); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.1
    done
    kill -KILL "$pid" 2>/dev/null || true
  done
}

case "${1:-}" in
  install) install ;;
  start) [ $# = 4 ] || { echo "usage: $0 start DIR CTLD_PORT SLURMD_PORT" >&2; exit 2; }; start "$2" "$3" "$4" ;;
  stop) [ $# = 2 ] || { echo "usage: $0 stop DIR" >&2; exit 2; }; stop "$2" ;;
  *) echo "usage: $0 install | start DIR CTLD_PORT SLURMD_PORT | stop DIR" >&2; exit 2 ;;
esac
