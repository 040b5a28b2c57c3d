#!/usr/bin/env bash
# Many workers of many slots on one machine (deploy/SCALING.md, "Many workers on one machine"):
# WORKERS worker processes of SLOTS slots each (64 × 16 = 1,024 slots by default, oversubscribed
# on however many cores there are), one coordinator, a run of JOB cut to GENERATIONS. Checks that
# generations.csv is the in-process run's and that every evaluation was taken once, and prints
# the coordinator's own CPU per evaluation and the dispatch counters.
#   usage: deploy/many-workers.sh [WORKERS [SLOTS [GENERATIONS [JOB [SEED]]]]]
# Needs a release build (`cargo build --release -p coordinator`); writes into runs/many-workers/.
set -euo pipefail
cd "$(dirname "$0")/.."
workers=${1:-64}
slots=${2:-16}
generations=${3:-6}
job=${4:-scenarios/biped-robust.toml}
seed=${5:-1}
bin=target/release/coordinator
out=runs/many-workers
[ -x "$bin" ] || { echo "many-workers: build first: cargo build --release -p coordinator" >&2; exit 2; }
rm -rf "$out"
mkdir -p "$out"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done; }
trap cleanup EXIT

say() { echo "many-workers: $*"; }
say "reference: $job, seed $seed, $generations generations, in process"
RUST_LOG=warn "$bin" --job "$job" --seed "$seed" --generations "$generations" --in-process \
  --no-progress --out "$out/in-process" > "$out/in-process.log"

say "bus: $workers workers × $slots slots"
fifo="$out/coordinator.out"
mkfifo "$fifo"
(
  TIMEFORMAT='%U %S'
  { time RUST_LOG=warn "$bin" --job "$job" --seed "$seed" --generations "$generations" \
      --listen tcp/127.0.0.1:0 --local-workers 0 --min-workers "$workers" --verify 0 \
      --no-progress --out "$out/bus" > "$fifo" 2> "$out/coordinator.log"; } 2> "$out/coordinator.cpu"
) &
pids+=($!)
exec 3< "$fifo"
endpoint=""
deadline=$((SECONDS + 60))
while [ -z "$endpoint" ] && [ $SECONDS -lt $deadline ]; do
  read -r -t 60 line <&3 || break
  echo "$line" >> "$out/coordinator.stdout"
  case "$line" in "listening on "*) endpoint=${line#listening on } ;; esac
done
[ -n "$endpoint" ] || { say "the coordinator did not say where it listens"; exit 1; }
for i in $(seq 1 "$workers"); do
  RUST_LOG=warn "$bin" worker --connect "$endpoint" --mode client --slots "$slots" --id "many-$i" \
    > /dev/null 2> "$out/worker-$i.log" &
  pids+=($!)
done
cat <&3 >> "$out/coordinator.stdout"
wait "${pids[0]}"

if cmp -s "$out/in-process/generations.csv" "$out/bus/generations.csv"; then
  say "PASS: generations.csv is the in-process one"
else
  say "FAIL: generations.csv differs from the in-process one"
  diff "$out/in-process/generations.csv" "$out/bus/generations.csv" | head -5
  exit 1
fi
evaluations=$(awk -F, 'END { print $2 }' "$out/bus/generations.csv")
read -r user sys < "$out/coordinator.cpu"
awk -v u="$user" -v s="$sys" -v n="$evaluations" \
  'BEGIN { printf "many-workers: coordinator CPU %.2f s for %d evaluations: %.0f µs per evaluation\n", u + s, n, (u + s) * 1e6 / n }'
grep -E "^(dispatched|requests|lost_replies|timeouts|redispatched|straggler_duplicates|duplicate_replies|stale_replies|malformed_replies) " \
  "$out/bus/summary.toml" | tr '\n' ' ' | sed 's/^/many-workers: /'
echo
