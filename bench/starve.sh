#!/usr/bin/env bash
# What a starved loop does to the simulated finger in `fingerd run`, with the plant in lockstep (the
# default) and in wall time (`hardware.sim_time`): the loop pinned to CPU 1, and there, for 20 ms of
# every 100 ms, a SCHED_FIFO 99 busy loop above it; against the same without the hog. Two cases on
# the simulated hand: middle stepped from 30° to 55° (its overshoot, of the true angle), and index
# holding 25° against a leak of 2 % of K1's conductance (the mean |true angle - 25°| over 2 s).
# Prints one line per case and writes bench/out/starve.csv (mode, hog, case, figure_deg, overruns).
# Run as root (SCHED_FIFO for the hog). Usage: bench/starve.sh [ROUNDS] (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-1}
out=bench/out
mkdir -p "$out"
# The test profile's build: the daemon's crates optimised, as the tests run them.
cargo build -q --profile test -p softfinger-daemon --bin fingerd -p fingerctl --bin fingerctl
bin=target/debug
printf 'duration_s = 3600.0\n[[leak]]\nat_s = 0.0\nconductance_ratio = 0.02\n' > "$out/starve-leak.toml"

# hog: busy for 20 ms of every 100 ms at SCHED_FIFO 99 on CPU 1, until killed.
hog() {
  chrt -f 99 taskset -c 1 python3 -c '
import time
while True:
    end = time.monotonic() + 0.020
    while time.monotonic() < end:
        pass
    time.sleep(0.080)'
}

# figure CSV FINGER KIND TARGET FROM_S: from the record, the overshoot past TARGET (KIND step) or the
# mean |true angle - TARGET| (KIND hold) of FINGER after FROM_S.
figure() {
  python3 - "$@" <<'PY'
import csv, sys
path, finger, kind, target, from_s = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
rows = [r for r in csv.DictReader(open(path)) if r["finger"] == finger]
t0 = float(rows[0]["t_s"])
angles = [float(r["theta_true_deg"]) for r in rows if float(r["t_s"]) - t0 >= from_s]
if kind == "step":
    print(f"{max(a - target for a in angles):.3f}")
else:
    print(f"{sum(abs(a - target) for a in angles) / len(angles):.3f}")
PY
}

echo "mode,hog,case,figure_deg,overruns" > "$out/starve.csv"
for round in $(seq "$rounds"); do
  for mode in lockstep wall; do
    for starved in no yes; do
      sed "s/^\[loop\]$/[loop]\ncpu = 1/" config/sim.toml > "$out/starve.toml"
      printf '\n[hardware]\nsim_time = "%s"\n' "$mode" >> "$out/starve.toml"
      instance="starve$$"
      ctl=("$bin/fingerctl" --instance "$instance")
      # The hog first: its interpreter's start, at SCHED_FIFO 99 too, would stall the loop for over
      # the 100 ms after which the daemon faults every finger (loop stalled).
      hog_pid=
      if [ "$starved" = yes ]; then hog & hog_pid=$!; sleep 1; fi
      "$bin/fingerd" run --config "$out/starve.toml" --instance "$instance" --scenario "$out/starve-leak.toml" \
        --finger index 2> "$out/starve-fingerd.log" &
      daemon=$!
      for _ in $(seq 100); do "${ctl[@]}" status >/dev/null 2>&1 && break; sleep 0.1; done
      before=$("${ctl[@]}" status --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["overruns"])')
      "${ctl[@]}" set middle 30 && "${ctl[@]}" set index 25
      sleep 2
      "${ctl[@]}" record --duration-s 4 --out "$out/starve-record.csv" 2>/dev/null &
      recorder=$!
      sleep 0.5
      "${ctl[@]}" set middle 55
      wait $recorder
      after=$("${ctl[@]}" status --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["overruns"])')
      [ -z "$hog_pid" ] || { pkill -P "$hog_pid" || true; kill "$hog_pid" 2>/dev/null || true; }
      kill -TERM $daemon; wait $daemon || true
      step=$(figure "$out/starve-record.csv" middle step 55 0.5)
      hold=$(figure "$out/starve-record.csv" index hold 25 2.0)
      overruns=$((after - before))
      echo "$mode,$starved,step 30->55 overshoot,$step,$overruns" >> "$out/starve.csv"
      echo "$mode,$starved,hold 25 under a leak mean error,$hold,$overruns" >> "$out/starve.csv"
      printf 'plant %-8s hog %-3s  step 30->55: overshoot %6s deg   hold 25 deg under a leak: mean error %6s deg   (%s periods missed)\n' \
        "$mode" "$starved" "$step" "$hold" "$overruns"
    done
  done
done
