#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, for testing the SLURM workflow profile.
#
#   scripts/slurm-cluster.sh up      start munged, slurmctld and slurmd (this host is both the
#                                    controller and the only compute node); wait until idle
#   scripts/slurm-cluster.sh down    stop them again, by the PIDs that `up` recorded
#   scripts/slurm-cluster.sh status  exit 0 if all three daemons run
#   scripts/slurm-cluster.sh env     print `export SLURM_CONF=...` for the clients
#
# It links /etc/slurm/slurm.conf to its config (unless that file exists and is not a link).
#
# Needs root and Debian's slurm-wlm + munge packages (`apt-get install slurm-wlm`). No systemd,
# no accounting database: job state comes from `squeue` (MinJobAge is set high enough for the
# executor plugin's `--slurm-status-command squeue`). The node advertises CPUS/MEM (default 8
# CPUs, 32 GB) whatever the hardware (`config_overrides`), so that the profile's per-rule
# resources fit; the jobs then share the real cores. Everything lives in $STATE.
set -euo pipefail

STATE=${PDTORCH_SLURM_STATE:-/tmp/pdtorch-slurm}
CPUS=${PDTORCH_SLURM_CPUS:-8}
MEM=${PDTORCH_SLURM_MEM_MB:-32000}
HOST=$(hostname -s)
CONF=$STATE/slurm.conf

die() { echo "slurm-cluster: $*" >&2; exit 1; }

write_conf() {
    mkdir -p "$STATE"/{spool/ctld,spool/d,log,run}
    chown -R slurm:slurm "$STATE/spool/ctld" "$STATE/log"
    cat > "$CONF" <<CONF
ClusterName=pdtorch
SlurmctldHost=$HOST
SlurmUser=slurm
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/spool/ctld
SlurmdSpoolDir=$STATE/spool/d
SlurmctldPidFile=$STATE/run/slurmctld.pid
SlurmdPidFile=$STATE/run/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
SlurmctldPort=${PDTORCH_SLURMCTLD_PORT:-6817}
SlurmdPort=${PDTORCH_SLURMD_PORT:-6818}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
SlurmdParameters=config_overrides
ReturnToService=2
MinJobAge=600
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
}

running() { [[ -f $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

up() {
    [[ $(id -u) == 0 ]] || die "needs root (it starts munged, slurmctld and slurmd)"
    for bin in munged slurmctld slurmd sinfo; do
        command -v "$bin" >/dev/null || die "$bin not found: apt-get install slurm-wlm"
    done
    write_conf
    export SLURM_CONF=$CONF
    # The job steps (srun inside a batch job) read the default path, not $SLURM_CONF:
    # link it there unless the machine has a slurm.conf of its own.
    if [[ ! -e /etc/slurm/slurm.conf || -L /etc/slurm/slurm.conf ]]; then
        mkdir -p /etc/slurm && ln -sfn "$CONF" /etc/slurm/slurm.conf
    fi
    # munge: the package's key, its own socket directory
    mkdir -p /run/munge && chown munge:munge /run/munge
    if ! running "$STATE/run/munged.pid"; then
        [[ -f /etc/munge/munge.key ]] || { mungekey --create --force; chown munge:munge /etc/munge/munge.key; }
        mkdir -p /var/log/munge /var/lib/munge && chown munge:munge /var/log/munge /var/lib/munge
        runuser -u munge -- munged --force  # forks; writes /run/munge/munged.pid
        for _ in $(seq 1 20); do [[ -s /run/munge/munged.pid ]] && break; sleep 0.25; done
        cp /run/munge/munged.pid "$STATE/run/munged.pid"
    fi
    running "$STATE/run/slurmctld.pid" || slurmctld -f "$CONF"
    running "$STATE/run/slurmd.pid" || slurmd -f "$CONF"
    for _ in $(seq 1 60); do  # up to 30 s
        state=$(sinfo -h -N -o %t 2>/dev/null | head -1 || true)
        if [[ $state == idle* || $state == mix* || $state == alloc* ]]; then
            echo "slurm-cluster: up ($HOST: $CPUS CPUs, $MEM MB; SLURM_CONF=$CONF)"
            return 0
        fi
        sleep 0.5
    done
    echo "slurm-cluster: node state '${state:-none}' after 30 s; logs in $STATE/log" >&2
    tail -5 "$STATE"/log/*.log >&2 || true
    return 1
}

down() {
    local pidfile pid
    for pidfile in "$STATE/run/slurmd.pid" "$STATE/run/slurmctld.pid" "$STATE/run/munged.pid"; do
        if running "$pidfile"; then
            pid=$(cat "$pidfile")
            kill "$pid"
            for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
            kill -0 "$pid" 2>/dev/null && kill -9 "$pid"
        fi
        rm -f "$pidfile"
    done
    if [[ $(readlink /etc/slurm/slurm.conf 2>/dev/null) == "$CONF" ]]; then
        rm -f /etc/slurm/slurm.conf
    fi
    echo "slurm-cluster: down"
}

case ${1:-} in
    up) up ;;
    down) down ;;
    env) echo "export SLURM_CONF=$CONF" ;;
    status)
        for d in munged slurmctld slurmd; do running "$STATE/run/$d.pid" || exit 1; done
        echo "slurm-cluster: running ($CONF)" ;;
    *) die "usage: $0 up|down|status|env" ;;
esac
