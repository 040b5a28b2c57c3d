#!/usr/bin/env bash
# Copies the worker binary (and each host's credentials) to a list of hosts over ssh, starts N
# workers on each, and checks that they joined the bus.
#
#   deploy/start-workers.sh [-n N] [-b BINARY] [-c CERTS_DIR] [-m MODE] ENDPOINT HOSTS_FILE [worker flags...]
#
#   ENDPOINT    where workers connect: tls/coordinator.lab:7447 (with credentials),
#               tcp/coordinator.lab:7447 (without), or a router's endpoint with -m client
#   HOSTS_FILE  one ssh destination per line (`user@lab-07`); `#` starts a comment
#   -n N        workers per host (default 1; each runs one evaluation per core unless --slots)
#   -b BINARY   the worker binary to copy (default target/release/worker)
#   -c CERTS    make-certs.sh's output: CERTS/<host>/ is copied to the host (host = the part after @)
#   -m MODE     peer (default) or client (through a router)
# Everything lands in ~/.gge on the host; logs are ~/.gge/worker-<i>.log. A worker that joined
# logs "connected to the bus"; one that cannot says why and keeps retrying, and this script names
# it. Stop them with deploy/stop-workers.sh HOSTS_FILE.
set -euo pipefail
n=1 binary=target/release/worker certs="" mode=peer
while getopts "n:b:c:m:" opt; do
  case $opt in
    n) n=$OPTARG ;; b) binary=$OPTARG ;; c) certs=$OPTARG ;; m) mode=$OPTARG ;;
    *) exit 2 ;;
  esac
done
shift $((OPTIND - 1))
if [ $# -lt 2 ]; then
  echo "usage: $0 [-n N] [-b BINARY] [-c CERTS_DIR] [-m MODE] ENDPOINT HOSTS_FILE [worker flags...]" >&2
  exit 2
fi
endpoint=$1 hosts=$2
shift 2
[ -x "$binary" ] || { echo "$0: no worker binary at $binary (cargo build --release -p worker)" >&2; exit 1; }
join_timeout=${GGE_JOIN_TIMEOUT:-30}
ssh_opts=(-o BatchMode=yes -o ConnectTimeout=10)
failed=0
for host in $(grep -v '^\s*\(#\|$\)' "$hosts"); do
  name=${host#*@}
  creds_flag=""
  ssh -n "${ssh_opts[@]}" "$host" "mkdir -p ~/.gge && chmod 700 ~/.gge && rm -f ~/.gge/worker-*.log"
  scp -q "${ssh_opts[@]}" "$binary" "$host:.gge/worker"
  if [ -n "$certs" ]; then
    [ -d "$certs/$name" ] || { echo "$0: no $certs/$name (deploy/make-certs.sh $certs $name)" >&2; exit 1; }
    scp -q -r "${ssh_opts[@]}" "$certs/$name/." "$host:.gge/credentials"
    creds_flag="--credentials .gge/credentials"
  fi
  echo "$host: starting $n worker(s) -> $endpoint"
  ssh -n "${ssh_opts[@]}" "$host" "cd ~ && for i in \$(seq 1 $n); do
      nohup .gge/worker --mode $mode --connect $endpoint $creds_flag --id $name-\$i $* \
        > .gge/worker-\$i.log 2>&1 < /dev/null & echo \$! >> .gge/workers.pid
    done"
  joined=0
  for _ in $(seq 1 "$join_timeout"); do
    joined=$(ssh -n "${ssh_opts[@]}" "$host" "grep -l 'connected to the bus' .gge/worker-*.log 2>/dev/null | wc -l")
    [ "$joined" -ge "$n" ] && break
    sleep 1
  done
  if [ "$joined" -ge "$n" ]; then
    echo "$host: $joined worker(s) joined"
  else
    echo "$host: only $joined of $n worker(s) joined within ${join_timeout} s; their last lines:" >&2
    ssh -n "${ssh_opts[@]}" "$host" "tail -n 3 .gge/worker-*.log" >&2 || true
    failed=1
  fi
done
exit $failed
