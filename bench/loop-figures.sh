#!/usr/bin/env bash
# The daemon's timing figures on this machine: fingerd at 5 kHz with five simulated fingers under
# SCHED_FIFO for DURATION seconds, measured through its telemetry by 8 subscribers, then cyclictest
# (Debian's rt-tests) at the same priority and period for the kernel's own limit.
# Usage: bench/loop-figures.sh [DURATION_S]   (run as root for SCHED_FIFO and mlockall)
set -euo pipefail
cd "$(dirname "$0")/.."
duration=${1:-60}
cargo build --release -q -p softfinger-daemon --bin fingerd
cargo build --release -q -p softfinger-client --example loop_figures
command -v cyclictest >/dev/null || apt-get install -y -qq rt-tests >/dev/null
instance="bench$$"
./target/release/fingerd run --instance "$instance" 2> "/tmp/$instance.log" &
daemon=$!
trap 'kill -TERM $daemon 2>/dev/null || true' EXIT
sleep 1
echo "== fingerd (5 kHz, 5 fingers, priority 80), ${duration} s"
./target/release/examples/loop_figures "$instance" "$duration" 8
kill -TERM $daemon; wait $daemon || true
tail -1 "/tmp/$instance.log"
loops=$((duration * 5000))
echo "== cyclictest -m -p 80 -i 200 -l $loops (same priority and period)"
cyclictest -q -m -p 80 -i 200 -l "$loops" -h 2000 > "/tmp/$instance.cyclictest"
python3 - "/tmp/$instance.cyclictest" <<'PY'
import sys
hist = {}
for line in open(sys.argv[1]):
    if line.startswith('#') or not line.strip():
        continue
    parts = line.split()
    if len(parts) >= 2 and parts[0].isdigit():
        hist[int(parts[0])] = int(parts[1])
total = sum(hist.values())
def pct(p):
    acc = 0
    for us in sorted(hist):
        acc += hist[us]
        if acc >= p * total:
            return us
    return max(hist) if hist else float('nan')
maxline = [l for l in open(sys.argv[1]) if l.startswith('# Max Latencies')]
print(f"cyclictest latency µs: p50 {pct(0.5)} p99 {pct(0.99)} p99.9 {pct(0.999)} max {maxline[0].split(':')[1].strip() if maxline else '?'} ({total} samples)")
PY
