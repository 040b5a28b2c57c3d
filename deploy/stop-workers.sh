#!/usr/bin/env bash
# Stops the GGE workers that deploy/start-workers.sh started (by the process ids it recorded):
#   deploy/stop-workers.sh HOSTS_FILE
set -euo pipefail
[ $# -eq 1 ] || { echo "usage: $0 HOSTS_FILE" >&2; exit 2; }
for host in $(grep -v '^\s*\(#\|$\)' "$1"); do
  echo "$host: stopping its workers"
  ssh -n -o BatchMode=yes -o ConnectTimeout=10 "$host" \
    'if [ -f .gge/workers.pid ]; then kill -TERM $(cat .gge/workers.pid) 2>/dev/null || true; rm -f .gge/workers.pid; fi'
done
