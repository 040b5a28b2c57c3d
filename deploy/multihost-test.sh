#!/usr/bin/env bash
# A lab on one machine: hosts made of Linux network namespaces on one bridge (10.77.0.0/24), a
# coordinator, a router, two workers and a rogue; runs a short job with mutual TLS, cuts one
# worker's link mid-run and restores it, and checks that generations.csv is the in-process one.
#
#   deploy/multihost-test.sh        (as root; uses target/release/coordinator and its `worker`
#                                    command, the build `cargo test --release` makes; builds it if absent)
#
# Cases: direct (workers connect to the coordinator), router (everyone a client of a zenohd; skipped
# with the command to install it when zenohd is not on PATH or in .tools/bin), refused (a worker
# whose certificate is not the lab's, and one without credentials, never join), lying (TODO).
# Exits 0 only if no case failed; where namespaces cannot be made it says why and exits 0.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${GGE_BIN_DIR:-$repo/target/release}
generations=${MULTIHOST_GENERATIONS:-200}
tag=g$$
work=$(mktemp -d -t gge-multihost.XXXXXX)   # under $TMPDIR
declare -A addr=([coord]=10.77.0.1 [router]=10.77.0.2 [w1]=10.77.0.11 [w2]=10.77.0.12 [rogue]=10.77.0.13)
pids=() failed=0 bridge="$tag-br"

say() { echo "multihost-test: $*"; }
skip() { say "SKIPPED: $*"; exit 0; }
ns() { echo "$tag-$1"; }

cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null; done
  for p in "${pids[@]}"; do wait "$p" 2> /dev/null; done
  for h in "${!addr[@]}"; do ip netns del "$(ns "$h")" 2> /dev/null; done
  ip link del "$bridge" 2> /dev/null
  [ -n "${KEEP:-}" ] && say "kept $work" || rm -rf "$work"
}

# wait_for SECONDS COMMAND...: polls every 0.2 s; fails after SECONDS.
wait_for() {
  local deadline=$((SECONDS + $1))
  shift
  until "$@"; do
    [ $SECONDS -ge $deadline ] && return 1
    sleep 0.2
  done
}

make_hosts() {
  [ "$(id -u)" = 0 ] || skip "network namespaces need root (id -u is $(id -u))"
  command -v ip > /dev/null || skip "no ip command (iproute2)"
  local err
  err=$(ip netns add "$(ns probe)" 2>&1) || skip "cannot make a network namespace: $err"
  ip netns del "$(ns probe)"
  trap cleanup EXIT
  ip link add "$bridge" type bridge && ip link set "$bridge" up || skip "cannot make a bridge"
  for h in "${!addr[@]}"; do
    local n; n=$(ns "$h")
    ip netns add "$n"
    ip link add "$tag-$h" type veth peer name eth0 netns "$n"
    ip link set "$tag-$h" master "$bridge" up
    ip -n "$n" addr add "${addr[$h]}/24" dev eth0
    ip -n "$n" link set eth0 up
    ip -n "$n" link set lo up
  done
  wait_for 10 reaches w1 "${addr[coord]}" || skip "the namespaces cannot reach each other over the bridge"
  say "hosts: $(for h in "${!addr[@]}"; do printf '%s=%s ' "$h" "${addr[$h]}"; done)"
}

# reaches HOST IP: a TCP connection from HOST to IP's port 9 is refused (not timed out).
reaches() {
  local out
  out=$(ip netns exec "$(ns "$1")" timeout 2 bash -c "exec 3<>/dev/tcp/$2/9" 2>&1)
  [[ $out == *refused* ]]
}

# start HOST LOG COMMAND...: runs COMMAND in HOST's namespace in the background.
start() {
  local host=$1 log=$2
  shift 2
  ip netns exec "$(ns "$host")" env RUST_LOG="${RUST_LOG:-info}" NO_COLOR=1 "$@" > "$log" 2>&1 &
  pids+=($!)
  last_pid=$!
}

stop_all() {
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null; done
  for p in "${pids[@]}"; do wait "$p" 2> /dev/null; done
  pids=()
}

rows() { [ -f "$1/generations.csv" ] && [ "$(wc -l < "$1/generations.csv")" -ge "$2" ]; }
gone() { ! kill -0 "$1" 2> /dev/null; }

setup() {
  [ -x "$bin/coordinator" ] || {
    say "building the coordinator"
    (cd "$repo" && cargo build --release -p coordinator) || { say "FAIL: build"; exit 1; }
  }
  "$repo/deploy/make-certs.sh" "$work/certs" "${addr[coord]}" "${addr[router]}" "${addr[w1]}" "${addr[w2]}" > /dev/null
  # The rogue trusts the lab's CA but its own certificate comes from another CA.
  "$repo/deploy/make-certs.sh" "$work/rogue-certs" "${addr[rogue]}" > /dev/null
  cp "$work/certs/ca.pem" "$work/rogue-certs/${addr[rogue]}/ca.pem"
  sed "s/^generations = .*/generations = $generations/" "$repo/tests/jobs/pendulum-short.toml" > "$work/job.toml"
  local t0=$SECONDS
  "$bin/coordinator" --job "$work/job.toml" --in-process --no-progress --out "$work/reference" > /dev/null 2>&1 \
    || { say "FAIL: the in-process reference run"; exit 1; }
  say "reference: $generations generations in process in $((SECONDS - t0)) s"
}

creds() { echo "$work/certs/${addr[$1]}"; }

# run_job CASE COORDINATOR_ENDPOINT_FLAGS WORKER_MODE WORKER_ENDPOINT: one run, w1's link cut mid-run.
run_job() {
  local case=$1 coord_flags=$2 wmode=$3 wendpoint=$4 out="$work/$1"
  start coord "$work/$case-coordinator.log" timeout 300 "$bin/coordinator" --job "$work/job.toml" \
    --out "$out" --local-workers 0 --min-workers 2 --no-progress --eval-timeout 10 \
    $coord_flags --credentials "$(creds coord)"
  local coord_pid=$last_pid
  for w in w1 w2; do
    start "$w" "$work/$case-$w.log" "$bin/coordinator" worker --mode "$wmode" --connect "$wendpoint" \
      --credentials "$(creds "$w")" --slots 1 --id "$case-$w"
  done
  if ! wait_for 120 rows "$out" 3; then
    say "FAIL [$case]: no generation within 120 s (see $work/$case-*.log)"
    tail -n 5 "$work/$case-"*.log
    return 1
  fi
  ip link set "$tag-w1" down
  say "[$case] cut w1's link after $(($(wc -l < "$out/generations.csv") - 1)) generation(s)"
  sleep 3
  ip link set "$tag-w1" up
  say "[$case] restored w1's link"
  if ! wait_for 240 gone "$coord_pid"; then
    say "FAIL [$case]: the run did not finish within 240 s"
    return 1
  fi
  if cmp -s "$out/generations.csv" "$work/reference/generations.csv"; then
    say "PASS [$case]: $(($(wc -l < "$out/generations.csv") - 1)) generations, generations.csv as in process"
  else
    say "FAIL [$case]: generations.csv differs from the in-process run"
    diff "$out/generations.csv" "$work/reference/generations.csv" | head -5
    return 1
  fi
}

case_direct() {
  local ep="tls/${addr[coord]}:7447"
  # The refused case's processes try to join this run from the start.
  start rogue "$work/refused-rogue.log" "$bin/coordinator" worker --connect "$ep" \
    --credentials "$work/rogue-certs/${addr[rogue]}" --slots 1 --id rogue
  start rogue "$work/refused-plain.log" "$bin/coordinator" worker --connect "$ep" --slots 1 --id plain
  run_job direct "--listen $ep" peer "$ep"
}

case_refused() {
  local ok=0
  for w in rogue plain; do
    local log="$work/refused-$w.log"
    wait_for 15 grep -q 'not on the bus' "$log"
    if grep -q "connected to the bus" "$log"; then
      say "FAIL [refused]: the $w worker joined"; ok=1
    else
      say "[refused] $w worker says: $(grep -m1 'not on the bus' "$log" | sed 's/^.*WARN //')"
    fi
  done
  if grep -q "rogue\|plain" "$work/direct/summary.toml" 2> /dev/null; then
    say "FAIL [refused]: the coordinator used a refused worker"; ok=1
  fi
  for what in certificate alert; do
    say "[refused] coordinator says: $(grep -m1 "WARN.*$what" "$work/direct-coordinator.log" | sed 's/^.*WARN //')"
  done
  [ $ok = 0 ] && say "PASS [refused]: neither the rogue-CA worker nor the plain one joined"
  return $ok
}

case_router() {
  local zenohd
  zenohd=$(command -v zenohd || ls "$repo/.tools/bin/zenohd" 2> /dev/null)
  if [ -z "$zenohd" ]; then
    say "SKIP [router]: no zenohd (cargo install zenohd --version 1.10.2 --locked --root $repo/.tools)"
    return 0
  fi
  local c; c=$(creds router)
  sed -e "s|/etc/gge/credentials|$c|" -e "s|tls/0.0.0.0:7447|tls/${addr[router]}:7447|" \
    "$repo/deploy/zenohd-tls.json5" > "$work/zenohd.json5"
  start router "$work/router-zenohd.log" "$zenohd" -c "$work/zenohd.json5"
  local ep="tls/${addr[router]}:7447"
  run_job router "--mode client --connect $ep" client "$ep"
}

make_hosts
setup
t0=$SECONDS
case_direct || failed=1
case_refused || failed=1
stop_all
case_router || failed=1
stop_all
say "SKIP [lying]: TODO: a lying worker quarantined needs the coordinator's result verification (issue 12, part 2)"
say "$( [ $failed = 0 ] && echo "all cases passed" || echo "some case FAILED (KEEP=1 keeps $work)") in $((SECONDS - t0)) s"
exit $failed
