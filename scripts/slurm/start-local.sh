#!/usr/bin/env bash
# Start a single-node SLURM on this machine (Debian's slurm-wlm and munge), for trying
# scripts/slurm/submit.sh. Run as root; stop with `start-local.sh stop`.
#
#   apt-get install -y slurmctld slurmd slurm-client munge
#   scripts/slurm/start-local.sh
set -euo pipefail
if [ "${1:-}" = stop ]; then
    for p in slurmd slurmctld munged; do
        [ -f "/run/eftb-slurm/$p.pid" ] && kill "$(cat "/run/eftb-slurm/$p.pid")" 2>/dev/null || true
    done
    exit 0
fi
host="$(hostname -s)"
cpus="$(nproc)"
mem="$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)"
mkdir -p /run/eftb-slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /etc/slurm /run/munge
# munge: a key, then the daemon.
if [ ! -s /etc/munge/munge.key ]; then
    mkdir -p /etc/munge
    dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null
fi
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
chmod 400 /etc/munge/munge.key
if ! pgrep -u munge munged >/dev/null; then
    runuser -u munge -- /usr/sbin/munged
fi
pgrep -u munge -o munged > /run/eftb-slurm/munged.pid
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=eftb
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/eftb-slurm/slurmctld.pid
SlurmdPidFile=/run/eftb-slurm/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
CONF
# No cgroup.conf: with linuxproc process tracking and no task plugin slurmd needs no cgroups
# (Debian 12's slurm 22.05 does not know CgroupPlugin=disabled).
pgrep -x slurmctld >/dev/null || /usr/sbin/slurmctld
pgrep -x slurmd >/dev/null || /usr/sbin/slurmd
for _ in $(seq 1 30); do
    if sinfo -h -o %T 2>/dev/null | grep -qE 'idle|mix|alloc'; then
        sinfo
        exit 0
    fi
    sleep 1
done
echo "start-local: the node did not come up; see /var/log/slurm/" >&2
sinfo || true
exit 1
