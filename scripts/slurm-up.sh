#!/usr/bin/env bash
# A one-node Slurm cluster on localhost for tests/it/sweep_slurm.rs; idempotent
# (when the node already answers idle, this only checks).
#
#   scripts/slurm-up.sh          write /etc/slurm/slurm.conf, start munged,
#                                slurmctld and slurmd, wait for the node
#   scripts/slurm-up.sh --down   stop the three daemons again
#
# Made for a VM without systemd and without usable cgroups: processes are
# tracked through /proc (proctrack/linuxproc), tasks are not confined
# (task/none), no accounting database, and both daemons run as root. The node
# gets this machine's CPUs and (a little less than) its memory. Needs the
# Debian packages slurm-wlm and munge (scripts/setup.sh --tests).
set -euo pipefail
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"

conf=/etc/slurm/slurm.conf
spool=/var/spool/slurm-dac
logs=/var/log/slurm-dac
ctld_pid=/run/slurmctld.pid
slurmd_pid=/run/slurmd.pid
munge_pid=/run/munge/munged.pid

alive() { [ -f "$1" ] && $SUDO kill -0 "$(cat "$1" 2>/dev/null)" 2>/dev/null; }

stop() {
  for p in "$slurmd_pid" "$ctld_pid" "$munge_pid"; do
    if alive "$p"; then
      $SUDO kill "$(cat "$p")"
      for _ in $(seq 50); do alive "$p" || break; sleep 0.1; done
    fi
    $SUDO rm -f "$p"
  done
}

if [ "${1:-}" = "--down" ]; then
  stop
  echo "slurm-up: stopped"
  exit 0
fi

for b in munged slurmctld slurmd sinfo; do
  command -v "$b" >/dev/null || { echo "slurm-up: $b not found (run scripts/setup.sh --tests)" >&2; exit 1; }
done

node=$(hostname -s)
cpus=$(nproc)
# RealMemory in MiB; 95 % of MemTotal so slurmd never finds less than configured.
mem=$(awk '/^MemTotal:/ { printf "%d", $2 / 1024 * 0.95 }' /proc/meminfo)

want=$(cat <<EOF
# Written by scripts/slurm-up.sh: one node on localhost for dac's tests.
ClusterName=dac-test
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SwitchType=switch/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
StateSaveLocation=$spool/ctld
SlurmdSpoolDir=$spool/d
SlurmctldPidFile=$ctld_pid
SlurmdPidFile=$slurmd_pid
SlurmctldLogFile=$logs/slurmctld.log
SlurmdLogFile=$logs/slurmd.log
SlurmctldTimeout=30
SlurmdTimeout=60
InactiveLimit=0
MinJobAge=30
KillWait=10
Waittime=0
SchedulerType=sched/backfill
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
)

node_state() { sinfo -h -n "$node" -o '%T' 2>/dev/null | head -n 1; }

if [ -f "$conf" ] && [ "$(cat "$conf")" = "$want" ] && alive "$munge_pid" \
   && alive "$ctld_pid" && alive "$slurmd_pid" && [ "$(node_state)" = "idle" ]; then
  echo "slurm-up: node $node idle (already up)"
  exit 0
fi

# A changed configuration or a half-started cluster: start again from the top.
stop
$SUDO mkdir -p /etc/slurm "$spool/ctld" "$spool/d" "$logs"
printf '%s\n' "$want" | $SUDO tee "$conf" >/dev/null

# munge: a key readable only by the munge user, then the daemon as that user.
$SUDO mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
if [ ! -s /etc/munge/munge.key ]; then
  $SUDO dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
fi
$SUDO chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
$SUDO chmod 0700 /etc/munge /var/log/munge
$SUDO chmod 0400 /etc/munge/munge.key
$SUDO chmod 0755 /run/munge
$SUDO runuser -u munge -- /usr/sbin/munged
for _ in $(seq 50); do munge -n >/dev/null 2>&1 && break; sleep 0.1; done
munge -n | unmunge >/dev/null || { echo "slurm-up: munged does not answer" >&2; exit 1; }

$SUDO slurmctld
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
$SUDO slurmd

for _ in $(seq 150); do
  s=$(node_state)
  case "$s" in
    idle) echo "slurm-up: node $node idle ($cpus CPUs, ${mem} MiB)"; exit 0 ;;
    down*|drain*|drained*) $SUDO scontrol update nodename="$node" state=resume 2>/dev/null || true ;;
  esac
  sleep 0.2
done
echo "slurm-up: node $node did not become idle (state '$(node_state)'); see $logs" >&2
exit 1
