#!/usr/bin/env bash
# The README's Slurm recipe on a real Slurm: a single-node cluster (this host as its only
# node) installed from Debian's packages and started here, an array of `evaluate --shard
# auto/N` tasks, then `merge`, whose files must equal one unsharded run's byte for byte.
#   bash tests/slurm/run.sh [ROADTEST_BINARY]      (root; .ci/run calls it)
# Exit 0: passed; 1: the merged files differ or a task failed; 0 with "skipped" where
# Slurm cannot be had (not root, no apt, packages unavailable).
set -uo pipefail
cd "$(dirname "$0")/../.."
bin=${1:-target/release/roadtest}
skip() { echo "slurm recipe: skipped: $*"; exit 0; }
[ "$(id -u)" = 0 ] || skip "needs root to start munged, slurmctld and slurmd"
if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
    command -v apt-get > /dev/null || skip "no slurm-wlm and no apt-get to install it"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge > /tmp/roadtest-slurm-apt.log 2>&1 \
        || skip "apt-get could not install slurm-wlm munge (see /tmp/roadtest-slurm-apt.log)"
fi
[ -x "$bin" ] || { echo "slurm recipe: $bin is not built"; exit 1; }
bin=$(realpath "$bin")
work=$(mktemp -d /tmp/roadtest-slurm.XXXXXX)
host=$(hostname -s)
cpus=$(nproc)
mkdir -p "$work"/{spool,state,log} /etc/slurm /run/munge /var/log/munge /var/lib/munge
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=roadtest
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
[ -s /etc/munge/munge.key ] || { mkdir -p /etc/munge; dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2> /dev/null; }
chown -R munge:munge /etc/munge /run/munge /var/log/munge /var/lib/munge 2> /dev/null
chmod 400 /etc/munge/munge.key
pgrep -x munged > /dev/null || su -s /bin/sh munge -c munged 2> /dev/null || munged --force
pgrep -x slurmctld > /dev/null || slurmctld
pgrep -x slurmd > /dev/null || slurmd
for _ in $(seq 30); do
    sinfo -h -o %T 2> /dev/null | grep -qE "idle|mixed" && break
    scontrol update nodename="$host" state=resume > /dev/null 2>&1
    sleep 1
done
sinfo -h -o %T 2> /dev/null | grep -qE "idle|mixed" || skip "the single-node cluster did not come up (logs in $work/log)"
protocol=$(realpath tests/data/mini-recovery.toml)
cd "$work"
# The README's recipe, at the size of a test: 2 tasks, then one merge.
sbatch --wait --array=0-1 --cpus-per-task=1 --output="$work/log/task-%a.out" --wrap \
    "$bin evaluate --protocol $protocol --policy expert --shard auto/2 --jobs 1 --out runs/rec-\$SLURM_ARRAY_TASK_ID" \
    || { echo "slurm recipe: an array task failed"; cat "$work"/log/task-*.out; exit 1; }
"$bin" merge --out runs/rec runs/rec-0 runs/rec-1 > /dev/null || exit 1
"$bin" evaluate --protocol "$protocol" --policy expert --jobs 1 --out runs/single > /dev/null 2>&1 || exit 1
for f in episodes.csv summary.csv recovery.csv; do
    cmp -s runs/rec/$f runs/single/$f || { echo "slurm recipe: merged $f differs from one run's"; exit 1; }
done
echo "slurm recipe: 2-task array (shards $(cat "$work"/log/task-*.out | grep -c 'episodes,') ok) merged byte-identical to one run (episodes.csv, summary.csv, recovery.csv) in $work"
