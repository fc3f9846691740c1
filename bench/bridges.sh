#!/usr/bin/env bash
# Whether the bridges touch the loop's timing, in one run (as root): fingerd at 5 kHz, its loop
# pinned to CPU 0, measured by one telemetry subscriber (client/examples/loop_figures.rs) for
# DURATION_S alone, then for DURATION_S again while `fingerctl foxglove` (default 200 Hz, with a
# client subscribed to every channel), `fingerctl record --out FILE.mcap` and `fingerctl monitor`
# (under tmux) run, pinned to CPU 1 as a deployment would keep them off the loop's CPU. Prints the
# loop's figures of both phases and the CPU each bridge used.
# Usage: bench/bridges.sh [DURATION_S]
set -euo pipefail
cd "$(dirname "$0")/.."
duration=${1:-30}
source bench/common.sh
bench_python websockets
bench_apt tmux tmux

instance="br$$"
ctl=(./target/release/fingerctl --instance "$instance")
bridge=(taskset -c 1 ./target/release/fingerctl --instance "$instance")
bench_fingerd "$instance" "$out/bridges-fingerd.log"
pids=()
cleanup() { kill "${pids[@]}" 2>/dev/null || true; tmux kill-session -t "$instance" 2>/dev/null || true; kill -TERM $daemon 2>/dev/null || true; }
trap cleanup EXIT
"${ctl[@]}" set index 30

cpu_s() { awk '{ print ($14 + $15) / 100 }' "/proc/$1/stat"; }

echo "== the loop alone, ${duration} s"
./target/release/examples/loop_figures "$instance" "$duration" 1 | grep -E "wake-up|overruns|lost"

echo "== the loop with the bridges, ${duration} s"
"${bridge[@]}" foxglove --port 0 2> "$out/bridges-foxglove.log" &
foxglove=$!; pids+=($foxglove)
for _ in $(seq 50); do grep -q "ws://" "$out/bridges-foxglove.log" && break; sleep 0.1; done
url=$(grep -o 'ws://[^ ]*' "$out/bridges-foxglove.log")
taskset -c 1 "$venv/bin/python" bench/foxglove_subscriber.py "$url" $((duration + 5)) > "$out/bridges-subscriber.txt" &
pids+=($!)
"${bridge[@]}" record --duration-s $((duration + 5)) --out "$out/bridges.mcap" 2> "$out/bridges-record.log" &
record=$!; pids+=($record)
tmux new-session -d -s "$instance" -x 120 -y 40 "${bridge[*]} monitor"
monitor=$(tmux list-panes -t "$instance" -F '#{pane_pid}')
sleep 0.5
before=( "$(cpu_s $foxglove)" "$(cpu_s $record)" "$(cpu_s $monitor)" )
./target/release/examples/loop_figures "$instance" "$duration" 1 | grep -E "wake-up|overruns|lost"
after=( "$(cpu_s $foxglove)" "$(cpu_s $record)" "$(cpu_s $monitor)" )
wait $record || true
cat "$out/bridges-record.log" "$out/bridges-subscriber.txt"
names=(foxglove record monitor)
for i in 0 1 2; do
  awk -v n="${names[$i]}" -v a="${before[$i]}" -v b="${after[$i]}" -v d="$duration" \
    'BEGIN { printf "CPU of fingerctl %s: %.1f %% of a core\n", n, 100 * (b - a) / d }'
done
