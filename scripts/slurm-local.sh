#!/usr/bin/env bash
# A one-node SLURM cluster on localhost, to run the workflow through profiles/slurm on this machine:
#
#   scripts/slurm-local.sh start    # install (Debian's slurm-wlm and munge, as root with apt-get) and start
#   scripts/slurm-local.sh status   # print the node and the queue; exit 1 if the cluster does not answer
#   scripts/slurm-local.sh stop     # stop the daemons (what was installed stays)
#
# One partition, `standard` (profiles/slurm's default), holding this machine's cores and memory; no
# accounting database, so the executor plugin reads job states from squeue (--slurm-status-command squeue,
# with MinJobAge long enough that a finished job stays listed) and submits without an account
# (--slurm-no-account). Its state lives under $SLURM_LOCAL (default /var/tmp/hjcp-slurm). Meant for tests and
# for trying the profile; a real cluster has its own configuration (docs/workflow.md, "On a cluster").
set -euo pipefail

ROOT=${SLURM_LOCAL:-/var/tmp/hjcp-slurm}
CONF=/etc/slurm/slurm.conf
PARTITION=standard

die() { echo "slurm-local: $*" >&2; exit 2; }

install() {
    if command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null; then
        return
    fi
    [ "$(id -u)" = 0 ] || die "slurm-wlm and munge are not installed, and only root can install them (apt-get)"
    command -v apt-get >/dev/null || die "slurm-wlm and munge are not installed, and there is no apt-get here"
    echo "slurm-local: installing Debian's slurm-wlm and munge"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
}

write_config() {
    local cpus mem host
    cpus=$(nproc)
    mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))  # MB, less 1 GB for the system
    host=$(hostname -s)
    mkdir -p "$ROOT/state" "$ROOT/spool" "$ROOT/log" /etc/slurm
    cat > "$CONF" <<EOF
# Written by scripts/slurm-local.sh: a one-node cluster on this machine.
ClusterName=hjcp-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$ROOT/state
SlurmdSpoolDir=$ROOT/spool
SlurmctldPidFile=$ROOT/slurmctld.pid
SlurmdPidFile=$ROOT/slurmd.pid
SlurmctldLogFile=$ROOT/log/slurmctld.log
SlurmdLogFile=$ROOT/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
MinJobAge=86400
KillWait=5
InactiveLimit=0
SlurmdTimeout=60
MpiDefault=none
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=$PARTITION Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
}

start() {
    install
    write_config
    if [ ! -s /etc/munge/munge.key ]; then
        (command -v mungekey >/dev/null && mungekey --create --keyfile /etc/munge/munge.key) \
            || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chown munge:munge /etc/munge/munge.key 2>/dev/null || true
    chmod 400 /etc/munge/munge.key
    mkdir -p /run/munge /var/log/munge /var/lib/munge
    chown munge:munge /run/munge /var/log/munge /var/lib/munge 2>/dev/null || true
    if ! pgrep -x munged >/dev/null; then
        if id munge >/dev/null 2>&1; then su -s /bin/sh munge -c "munged" || munged --force; else munged --force; fi
    fi
    pgrep -x slurmctld >/dev/null || slurmctld -c
    pgrep -x slurmd >/dev/null || slurmd -c
    for _ in $(seq 60); do
        if sinfo -h -o "%T" 2>/dev/null | grep -qE "^(idle|mixed|allocated)"; then
            echo "slurm-local: cluster up ($(sinfo -h -o '%P %D node, %c cpus, %m MB, %T'))"
            return
        fi
        sleep 1
    done
    die "the node did not come up; see $ROOT/log/slurmctld.log and slurmd.log"
}

stop() {
    scancel --user="$(id -un)" 2>/dev/null || true
    for daemon in slurmd slurmctld; do pkill -x "$daemon" 2>/dev/null || true; done
    for _ in $(seq 20); do pgrep -x slurmd >/dev/null || pgrep -x slurmctld >/dev/null || break; sleep 0.5; done
    echo "slurm-local: stopped"
}

status() {
    sinfo -h -o "%P %D node, %c cpus, %m MB, %T" || exit 1
    squeue
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    status) status ;;
    *) echo "usage: scripts/slurm-local.sh start | status | stop" >&2; exit 2 ;;
esac
