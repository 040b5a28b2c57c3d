#!/usr/bin/env bash
# Stops the GGE workers that deploy/start-workers.sh started: deploy/stop-workers.sh hosts.txt
set -euo pipefail
grep -v '^\s*\(#\|$\)' "$1" | while read -r host; do
  echo "stopping the worker on $host"
  ssh -n -o BatchMode=yes "$host" "pkill -TERM -x worker || true"
done
