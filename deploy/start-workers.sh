#!/usr/bin/env bash
# Starts one GGE worker on each host of a list, over ssh, connecting to the coordinator.
#
#   deploy/start-workers.sh COORDINATOR_HOST hosts.txt [extra worker flags]
#
# hosts.txt holds one ssh destination per line (`user@lab-07`); `#` starts a comment.
# Each host needs the `worker` binary on its PATH (cargo install --path worker, or copy
# target/release/worker). Workers run under nohup and log to ~/gge-worker.log; stop them
# with `deploy/stop-workers.sh hosts.txt`.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 COORDINATOR_HOST HOSTS_FILE [worker flags...]" >&2
  exit 2
fi
coordinator=$1
hosts=$2
shift 2
grep -v '^\s*\(#\|$\)' "$hosts" | while read -r host; do
  echo "starting a worker on $host"
  ssh -n -o BatchMode=yes "$host" \
    "nohup worker --connect tcp/${coordinator}:7447 $* > ~/gge-worker.log 2>&1 &"
done
