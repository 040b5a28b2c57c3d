#!/usr/bin/env bash
# A lab on one machine: hosts made of Linux network namespaces on one bridge (10.77.0.0/24), a
# coordinator, a router, two workers and a rogue; runs a short job with the lab's credentials,
# cuts one worker's link mid-run and restores it, and checks that generations.csv is the
# in-process one.
#
#   deploy/multihost-test.sh        (as root; uses target/release/coordinator and its `worker`
#                                    command, the build `cargo test --release` makes; builds it if absent)
#
# Cases: direct (workers connect to the coordinator), router (everyone a client of the
# project's router, `coordinator router`, with deploy/zenohd-usrpwd.json5), refused (a
# worker with a wrong password and one without credentials never join), lying (a worker that
# answers every evaluation with 1e12 is quarantined by the coordinator's verification against its
# own local worker; the run is undisturbed). The runs use user-password authentication over TCP:
# zenoh 1.10.2's TLS link can abort a process when a link is cut (eclipse-zenoh/zenoh#2557);
# mutual TLS is tested without cuts in tests/lab.rs.
# Exits 0 only if no case failed. Where namespaces cannot be made it says SKIPPED and why and
# exits 0, but where the run requires the lab (GGE_CI=1, which .ci/run sets, or
# GGE_REQUIRE_NETNS=1) that is a failure.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${GGE_BIN_DIR:-$repo/target/release}
generations=${MULTIHOST_GENERATIONS:-200}
tag=g$$
work=$(mktemp -d -t gge-multihost.XXXXXX)   # under $TMPDIR
declare -A addr=([coord]=10.77.0.1 [router]=10.77.0.2 [w1]=10.77.0.11 [w2]=10.77.0.12 [rogue]=10.77.0.13)
pids=() failed=0 bridge="$tag-br"

say() { echo "multihost-test: $*"; }
# required VAR: whether this run must have the piece VAR names (GGE_CI=1 requires every piece).
required() { [ "${GGE_CI:-}" = 1 ] || [ "${!1:-}" = 1 ]; }
skip() {
  if required GGE_REQUIRE_NETNS; then
    say "FAIL: $* (GGE_CI=1 or GGE_REQUIRE_NETNS=1: this run requires the lab)"
    exit 1
  fi
  say "SKIPPED: $*"
  exit 0
}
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
  ip netns exec "$(ns "$host")" env ${RUST_LOG:+RUST_LOG="$RUST_LOG"} NO_COLOR=1 "$@" > "$log" 2>&1 &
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
  "$repo/deploy/make-certs.sh" --usrpwd "$work/certs" "coordinator=${addr[coord]}" "router=${addr[router]}" "${addr[w1]}" "${addr[w2]}" > /dev/null
  # User-password only (no PEM files): the lab's usrpwd line; the rogue's password is wrong.
  for h in coord router w1 w2; do
    mkdir -p "$work/pw/$h" && cp "$work/certs/${addr[$h]}/usrpwd" "$work/pw/$h/usrpwd"
  done
  mkdir -p "$work/pw/rogue" && echo "gge:not-the-labs-password" > "$work/pw/rogue/usrpwd"
  sed "s/^generations = .*/generations = $generations/" "$repo/tests/jobs/pendulum-short.toml" > "$work/job.toml"
  local t0=$SECONDS
  "$bin/coordinator" --job "$work/job.toml" --in-process --no-progress --out "$work/reference" > /dev/null 2>&1 \
    || { say "FAIL: the in-process reference run"; exit 1; }
  say "reference: $generations generations in process in $((SECONDS - t0)) s"
}

creds() { echo "$work/pw/$1"; }

# run_job CASE COORDINATOR_FLAGS WORKER_MODE WORKER_ENDPOINT [W2_FLAGS]: one run, w1's link cut
# mid-run.
run_job() {
  local case=$1 coord_flags=$2 wmode=$3 wendpoint=$4 w2_flags=${5:-} out="$work/$1"
  start coord "$work/$case-coordinator.log" timeout 300 "$bin/coordinator" --job "$work/job.toml" \
    --out "$out" --no-progress --eval-timeout 10 \
    $coord_flags --credentials "$(creds coord)"
  local coord_pid=$last_pid
  for w in w1 w2; do
    local extra=""
    [ "$w" = w2 ] && extra=$w2_flags
    start "$w" "$work/$case-$w.log" "$bin/coordinator" worker --mode "$wmode" --connect "$wendpoint" \
      --credentials "$(creds "$w")" --slots 1 --id "$case-$w" $extra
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
  local ep="tcp/${addr[coord]}:7447"
  # The refused case's processes try to join this run from the start.
  start rogue "$work/refused-rogue.log" "$bin/coordinator" worker --connect "$ep" \
    --credentials "$work/pw/rogue" --slots 1 --id rogue
  start rogue "$work/refused-plain.log" "$bin/coordinator" worker --connect "$ep" --slots 1 --id plain
  run_job direct "--listen $ep --local-workers 0 --min-workers 2" peer "$ep"
}

case_lying() {
  local ep="tcp/${addr[coord]}:7447" out="$work/lying"
  # One local worker of the coordinator's (trusted), w1 honest, w2 lies on every evaluation.
  run_job lying "--listen $ep --local-workers 1 --min-workers 3" peer "$ep" "--lie 1e12" || return 1
  local q; q=$(grep -m1 '^quarantined_workers = ' "$out/summary.toml" | cut -d' ' -f3)
  if [ "$q" != 1 ]; then
    say "FAIL [lying]: quarantined_workers = ${q:-none} in summary.toml"
    return 1
  fi
  say "[lying] coordinator says: $(grep -m1 'differs from the accepted' "$work/lying-coordinator.log" | sed 's/^.*WARN //')"
  say "[lying] summary: $(grep -E '^(repeated|confirmed|mismatches|quarantined_workers|discarded_results|rollbacks) = ' "$out/summary.toml" | tr '\n' ' ')"
  say "PASS [lying]: the liar was quarantined and generations.csv is the in-process one"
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
  local said; said=$(grep -i 'DEBUG.*accept.*UsrPwd' "$work/direct-coordinator.log" | sed -e 's/^.*DEBUG //' -e 's/ at .*$//' | sort -u)
  if [ -z "$said" ]; then
    say "FAIL [refused]: the coordinator's log does not say why it refused a session"; ok=1
  else
    while read -r line; do say "[refused] coordinator says: $line"; done <<< "$said"
  fi
  [ $ok = 0 ] && say "PASS [refused]: neither the wrong-password worker nor the plain one joined"
  return $ok
}

case_router() {
  local c line; c=$(creds router); line=$(head -n1 "$c/usrpwd")
  sed -e "s|/etc/gge/credentials|$c|" -e "s|tcp/0.0.0.0:7447|tcp/${addr[router]}:7447|" \
    -e "s|\"USER\"|\"${line%%:*}\"|" -e "s|\"PASSWORD\"|\"${line#*:}\"|" \
    "$repo/deploy/zenohd-usrpwd.json5" > "$work/zenohd.json5"
  start router "$work/router.log" "$bin/coordinator" router -c "$work/zenohd.json5"
  local ep="tcp/${addr[router]}:7447"
  say "[router] coordinator router at $ep"
  run_job router "--mode client --connect $ep --local-workers 0 --min-workers 2" client "$ep"
}

make_hosts
setup
t0=$SECONDS
case_direct || failed=1
case_refused || failed=1
stop_all
case_router || failed=1
stop_all
case_lying || failed=1
stop_all
passed="all cases passed"
say "$( [ $failed = 0 ] && echo "$passed" || echo "some case FAILED (KEEP=1 keeps $work)") in $((SECONDS - t0)) s"
exit $failed
