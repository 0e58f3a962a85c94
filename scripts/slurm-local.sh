#!/usr/bin/env bash
# Runs CMD... against a single-node SLURM cluster of its own: munged, slurmctld and slurmd
# (Debian's `munge` and `slurm-wlm`), configured here in a temporary folder, with this machine's
# CPUs and memory as its one node, on 127.0.0.2. Meant to run inside a private
# network namespace (scripts/in-netns.sh scripts/slurm-local.sh CMD...): nothing listens
# outside it. CMD runs with SLURM_CONF set, so sbatch, squeue and sinfo reach this cluster; every
# daemon is stopped when CMD ends (or the script is killed), and the folder removed.
set -euo pipefail
if (($# == 0)); then
    echo "usage: scripts/in-netns.sh scripts/slurm-local.sh CMD [ARGS...]" >&2
    exit 2
fi
for tool in munged slurmctld slurmd sbatch; do
    command -v "$tool" >/dev/null || { echo "slurm-local: $tool is missing (apt-get install slurm-wlm munge)" >&2; exit 3; }
done
# SLURM resolves its addresses with AI_ADDRCONFIG, which finds none where 127.0.0.1 is the only
# one: a second loopback address (in this namespace only) gives it one.
ip addr add 127.0.0.2/32 dev lo 2>/dev/null || true
work=$(mktemp -d /tmp/slurm-local.XXXXXX)
pids=()
stop() {
    for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
    for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
    rm -rf "$work"
}
trap stop EXIT
trap 'exit 143' TERM INT

# munge: a fresh key, its socket in the folder (not the system's /run/munge).
mkdir -p "$work/munge" "$work/state" "$work/spool"
head -c 1024 /dev/urandom >"$work/munge/munge.key"
chmod 711 "$work/munge" && chmod 400 "$work/munge/munge.key"
munged --foreground --force --key-file="$work/munge/munge.key" --socket="$work/munge/munge.sock" \
    --pid-file="$work/munge/munged.pid" --log-file="$work/munge/munged.log" --seed-file="$work/munge/munge.seed" 2>"$work/munged.err" &
pids+=($!)

node=$(hostname -s)
mem_mib=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512))
cat >"$work/slurm.conf" <<CONF
ClusterName=touchstone-local
SlurmctldHost=$node(127.0.0.2)
MailProg=/bin/true
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$work/munge/munge.sock
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SwitchType=switch/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
# Schedule at once on every event and at least every second (a test waits on this cluster).
SchedulerParameters=sched_interval=1,sched_min_interval=100000
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
ReturnToService=2
NodeName=$node NodeAddr=127.0.0.2 CPUs=$(nproc) RealMemory=$mem_mib State=UNKNOWN
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$work/slurm.conf
for _ in $(seq 50); do [[ -S $work/munge/munge.sock ]] && break; sleep 0.1; done
slurmctld -D -i 2>"$work/slurmctld.err" &
pids+=($!)
slurmd -D 2>"$work/slurmd.err" &
pids+=($!)
# The node is up when sinfo says it is idle (at most 30 s).
for _ in $(seq 300); do
    [[ $(sinfo -h -o %T 2>/dev/null) == idle ]] && break
    sleep 0.1
done
if [[ $(sinfo -h -o %T 2>/dev/null) != idle ]]; then
    echo "slurm-local: the node did not come up; slurmctld.log and slurmd.log:" >&2
    tail -n 20 "$work"/*.err "$work"/*.log >&2 || true
    exit 4
fi
"$@"
