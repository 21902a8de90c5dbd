#!/usr/bin/env bash
# A single-node Slurm on this machine (Debian's slurm-wlm + munge, loopback only), then the
# two-variant `sphpose ablate --launcher slurm` sweep through it: the slow test
# tests/experiments/ablation/test_slurm.py (submit, --status, scancel one job, --collect,
# --dry-run, resubmit: only the cancelled run reruns, resuming its checkpoint).
#
#   sudo scripts/slurm_single_node.sh            # needs root (apt-get, daemons)
#   PYTHON=.venv/bin/python scripts/slurm_single_node.sh
#   STOP=1 scripts/slurm_single_node.sh          # stop the daemons started here afterwards
#
# On a real cluster none of this is needed: `sphpose ablate --launcher slurm ...` (docs/ablations.md).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
[ -x "$PYTHON" ] || PYTHON=python3
[ "$(id -u)" = 0 ] || { echo "slurm_single_node.sh: run as root (it installs packages and starts daemons)" >&2; exit 2; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  echo "== installing slurm-wlm and munge"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

HOST=$(hostname -s)
CPUS=$(nproc)
MEM_MB=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 ))
CONF_DIR=/etc/slurm
[ -d /etc/slurm-llnl ] && [ ! -d /etc/slurm ] && CONF_DIR=/etc/slurm-llnl
mkdir -p "$CONF_DIR" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge /var/lib/munge /var/log/munge

echo "== munge"
if [ ! -s /etc/munge/munge.key ]; then
  mkdir -p /etc/munge
  if command -v mungekey >/dev/null; then mungekey --create --force >/dev/null; else
    dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none; fi
fi
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
chmod 0400 /etc/munge/munge.key
pgrep -x munged >/dev/null || su -s /bin/sh munge -c "munged" 2>/dev/null || munged --force
munge -n | unmunge >/dev/null && echo "munge: ok"

echo "== slurm.conf ($CONF_DIR, node $HOST: $CPUS CPUs, $MEM_MB MB)"
cat > "$CONF_DIR/slurm.conf" <<EOF
ClusterName=sphpose
SlurmctldHost=$HOST(127.0.0.1)
AuthType=auth/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
KillWait=30
MinJobAge=30
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
EOF

echo "== slurmctld, slurmd"
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd
for _ in $(seq 60); do
  state=$(sinfo -h -o %t 2>/dev/null | head -1 || true)
  case "$state" in idle|mix|alloc) break ;; esac
  scontrol update nodename="$HOST" state=resume >/dev/null 2>&1 || true
  sleep 1
done
sinfo
[ "$(sinfo -h -o %t | head -1)" = idle ] || { echo "node not idle; see /var/log/slurm/*.log" >&2; exit 1; }

echo "== the sweep through Slurm (tests/experiments/ablation/test_slurm.py)"
rc=0
PYTHONPATH=$PWD OMP_NUM_THREADS=1 "$PYTHON" -m pytest -q -p no:cacheprovider -m slow -rs \
  tests/experiments/ablation/test_slurm.py || rc=$?
if [ "${STOP:-0}" = 1 ]; then
  echo "== stopping slurmd, slurmctld"
  for f in /run/slurmd.pid /run/slurmctld.pid; do [ -s "$f" ] && kill "$(cat "$f")" || true; done
fi
exit $rc
