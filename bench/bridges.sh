#!/usr/bin/env bash
# Whether the bridges touch the loop's timing, in one run (as root): fingerd at 5 kHz, its loop
# pinned to CPU 0, measured by one telemetry subscriber (client/examples/loop_figures.rs) for
# DURATION_S alone, then for DURATION_S again while `fingerctl foxglove` (default 200 Hz, with a
# client subscribed to every channel), `fingerctl record --out FILE.mcap`, `fingerctl monitor`
# (under tmux) and `softfinger-zenoh` (default 50 Hz, with a remote Zenoh session subscribed to
# every key over loopback) run, pinned to CPU 1 as a deployment would keep them off the loop's CPU.
# Prints the loop's figures of both phases, the CPU each bridge used and what the remote session
# lost; then, for DURATION_S, remote setpoints over Zenoh and their latency to the loop.
# Usage: bench/bridges.sh [DURATION_S]
set -euo pipefail
cd "$(dirname "$0")/.."
duration=${1:-30}
source bench/common.sh
bench_python iceoryx2==0.10.0 websockets eclipse-zenoh==1.10.2
"$venv/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps ./client/python
bench_apt tmux tmux
cargo build --release -q -p softfinger-zenoh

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
endpoint="tcp/127.0.0.1:$((17000 + $$ % 1000))"
echo "bench:bench-secret" > "$out/zenoh-users.txt"
echo "{ transport: { auth: { usrpwd: { dictionary_file: \"$PWD/$out/zenoh-users.txt\" } } } }" > "$out/zenoh.json5"
printf '[zenoh]\nlisten = ["%s"]\nconfig_file = "%s"\n[commands]\nallow_usernames = ["bench"]\n' \
  "$endpoint" "$PWD/$out/zenoh.json5" > "$out/zenoh.toml"
taskset -c 1 ./target/release/softfinger-zenoh --config "$out/zenoh.toml" --instance "$instance" 2> "$out/bridges-zenoh.log" &
zenoh=$!; pids+=($zenoh)
for _ in $(seq 50); do grep -q "on Zenoh" "$out/bridges-zenoh.log" && break; sleep 0.1; done
remote=(taskset -c 1 "$venv/bin/python" bench/zenoh_remote.py "$endpoint" "$instance" bench bench-secret)
"${remote[@]}" $((duration + 5)) > "$out/bridges-zenoh-subscriber.txt" &
pids+=($!)
sleep 1
before=( "$(cpu_s $foxglove)" "$(cpu_s $record)" "$(cpu_s $monitor)" "$(cpu_s $zenoh)" )
./target/release/examples/loop_figures "$instance" "$duration" 1 | grep -E "wake-up|overruns|lost"
after=( "$(cpu_s $foxglove)" "$(cpu_s $record)" "$(cpu_s $monitor)" "$(cpu_s $zenoh)" )
wait $record || true
sleep 5
cat "$out/bridges-record.log" "$out/bridges-subscriber.txt" "$out/bridges-zenoh-subscriber.txt"
names=("fingerctl foxglove" "fingerctl record" "fingerctl monitor" softfinger-zenoh)
for i in 0 1 2 3; do
  awk -v n="${names[$i]}" -v a="${before[$i]}" -v b="${after[$i]}" -v d="$duration" \
    'BEGIN { printf "CPU of %s: %.1f %% of a core\n", n, 100 * (b - a) / d }'
done

# The remote latency with the Zenoh bridge alone beside the loop.
kill $foxglove; tmux kill-session -t "$instance"
echo "== remote setpoints over Zenoh, ${duration} s"
"${remote[@]}" "$duration" middle "$out/zenoh_setpoint_latency_us.csv"
