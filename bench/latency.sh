#!/usr/bin/env bash
# The daemon's timing under load, side by side in one run on this machine (as root, for SCHED_FIFO):
#   - fingerd at 5 kHz, five simulated fingers, its loop pinned to CPU 0 (priority 80);
#   - cyclictest at the same priority and period pinned to CPU 1, at the same time;
#   - a streaming client at 500 Hz (`fingerctl sine thumb`);
#   - the Rust client (client/examples/loop_figures.rs): 8 telemetry subscribers, the loop's wake-up
#     latency and overruns, setpoint → loop latency on `index`, lost telemetry;
#   - the Python client (bench/python_latency.py): setpoint → loop latency on `middle`.
# Writes bench/out/ (raw latencies, histograms, latency.png) and prints the figures.
# Usage: bench/latency.sh [DURATION_S]
set -euo pipefail
cd "$(dirname "$0")/.."
duration=${1:-60}
source bench/common.sh
bench_apt cyclictest rt-tests
bench_python iceoryx2==0.10.0 numpy matplotlib
"$venv/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps ./client/python

instance="lat$$"
bench_fingerd "$instance" "$out/fingerd.log"
trap 'kill -TERM $daemon 2>/dev/null || true' EXIT

loops=$((duration * 5000))
cyclictest -q -m -p 80 -i 200 -a 1 -l "$loops" -h 2000 > "$out/cyclictest.txt" &
cyclic=$!
./target/release/fingerctl --instance "$instance" sine thumb --bias-deg 30 --amp-deg 10 --freq-hz 0.5 \
  --duration-s $((duration + 10)) --stream-hz 500 2> "$out/stream.log" &
stream=$!
"$venv/bin/python" bench/python_latency.py "$instance" middle "$duration" "$out/python_setpoint_latency_us.csv" \
  > "$out/python.txt" &
python=$!
echo "== fingerd 5 kHz on CPU 0, cyclictest on CPU 1, a 500 Hz stream, 8 subscribers, ${duration} s"
./target/release/examples/loop_figures "$instance" "$duration" 8 "$out" | tee "$out/rust.txt"
wait $python; cat "$out/python.txt"
wait $cyclic
kill -TERM $stream 2>/dev/null || true
overruns=$(sed -n 's/^overruns during the run: \([0-9]*\).*/\1/p' "$out/rust.txt")
echo "== side by side"
"$venv/bin/python" bench/plot_latency.py "$out" 200 "$overruns" "$out/latency.png"
echo "plot: $out/latency.png"
