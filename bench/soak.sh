#!/usr/bin/env bash
# A soak of one fingerd (the simulated hand) under client churn for DURATION_S (default 3600):
#   - every 0.3 s a random client: set, step, sine, record or status, on a random finger; a third of
#     them SIGKILLed after 0.1–1 s; those aimed at thumb are refused (it is streamed at priority 5);
#   - a streaming client on thumb (`fingerctl sine`, priority 5) that never stops;
#   - a telemetry subscriber that keeps up and one that never reads (client/examples/soak_subscribers.rs).
# Every SOAK_SAMPLE_S (30; a twelfth of a run under 6 min) it samples the daemon's RSS (and its heap and
# shared-memory parts), fds, threads, the instance's iceoryx2 files,
# and from the status its overruns, dropped telemetry and refusals, into bench/out/soak.csv, then
# plots bench/out/soak.png (runs of 10 minutes or more, or SOAK_PLOT=1) and checks the targets, comparing the last sample (11 s after the churn's last
# clients are gone) with the first (before the churn): fds and threads within 2 of it, iceoryx2 files
# within 5, RSS within 5 % of the highest sample in the churn's first half (the heap's high-water
# mark; glibc trims the heap and takes it back as clients come and go); 0 telemetry lost by
# the subscriber that keeps up (but what overflowed its buffer while the host did not run it, which
# is printed), 0 unexpected exit codes (0; 3 for a refusal; 137 for a kill), the daemon never
# restarted (one process, one epoch) and stopping cleanly. Exits 1 if a target fails.
# Usage: bench/soak.sh [DURATION_S]   (SOAK_PROFILE=test uses the test profile's optimised build)
set -euo pipefail
cd "$(dirname "$0")/.."
duration=${1:-3600}
# A run under 6 minutes samples 12 times, so that the first half of its churn holds several samples.
every=${SOAK_SAMPLE_S:-$((duration >= 360 ? 30 : duration >= 12 ? duration / 12 : 1))}
profile=${SOAK_PROFILE:-release}
out=bench/out
mkdir -p "$out"
: > "$out/soak-clients.log"
if [ "$profile" = test ]; then
  # As the Rust tests build them (after tests/run.sh's Rust stage, nothing is built).
  tests/cargo-test.sh -q --no-run
else
  cargo build -q --profile "$profile" -p softfinger-daemon --bin fingerd -p fingerctl --bin fingerctl \
    -p softfinger-client --example soak_subscribers
fi
bin=target/$([ "$profile" = release ] && echo release || echo debug)
venv=target/python-venv
# The plot is drawn for runs of ten minutes or more (or SOAK_PLOT=1): the checks need none.
plot=${SOAK_PLOT:-$((duration >= 600 ? 1 : 0))}
if [ "$plot" != 0 ]; then
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check matplotlib
fi

instance="soak$$"
ctl=("$bin/fingerctl" --instance "$instance")
"$bin/fingerd" run --instance "$instance" 2> "$out/soak-fingerd.log" &
daemon=$!
for _ in $(seq 100); do "${ctl[@]}" status >/dev/null 2>&1 && break; sleep 0.1; done
pids=()
cleanup() { kill -9 "${pids[@]}" 2>/dev/null || true; kill -TERM $daemon 2>/dev/null || true; }
trap cleanup EXIT

"${ctl[@]}" sine thumb --bias-deg 30 --amp-deg 10 --freq-hz 0.5 --duration-s $((duration + 120)) --priority 5 \
  > /dev/null 2>> "$out/soak-clients.log" &
streamer=$!; pids+=($streamer)
"$bin/examples/soak_subscribers" "$instance" $((duration + 2)) > "$out/soak-subscribers.txt" &
subscribers=$!; pids+=($subscribers)

exits="$out/soak-exits.csv"
echo "kind,killed,code" > "$exits"
# One random client: its command line, whether it is killed, and its exit code, in $exits.
client() {
  local fingers=(thumb index middle ring little) finger kind args killed=0
  finger=${fingers[RANDOM % 5]}
  case $((RANDOM % 5)) in
    0) kind=set; args=(set "$finger" $((RANDOM % 60))) ;;
    1) kind=step; args=(step "$finger" "$((RANDOM % 60)),$((RANDOM % 60))" --dwell-s 0.3) ;;
    2) kind=sine; args=(sine "$finger" --bias-deg 30 --amp-deg 10 --freq-hz 1 --duration-s 1) ;;
    3) kind=record; args=(record --duration-s 0.5 --out "$out/soak-record-$BASHPID.csv") ;;
    4) kind=status; args=(status --json) ;;
  esac
  "${ctl[@]}" "${args[@]}" > /dev/null 2>> "$out/soak-clients.log" &
  local pid=$!
  if [ $((RANDOM % 3)) = 0 ]; then
    killed=1
    sleep "0.$((1 + RANDOM % 9))"
    kill -9 $pid 2>/dev/null || true
  fi
  local code=0
  wait $pid || code=$?
  rm -f "$out/soak-record-$BASHPID.csv"
  echo "$kind,$killed,$code" >> "$exits"
}

# One row of the CSV. A failed status query is an unexpected exit like any client's (kind
# "sampler"), and is tried again; three failures in a row end the soak.
sample() {
  local t=$1 status tries=0 code
  until status=$("${ctl[@]}" status --json 2>> "$out/soak-clients.log"); do
    code=$?
    echo "sampler,0,$code" >> "$exits"
    tries=$((tries + 1))
    [ $tries -lt 3 ] || { echo "soak: fingerd answered no status three times in a row" >&2; return 1; }
  done
  printf '%s,%s,%s,%s,%s,%s,%s\n' "$t" \
    "$(awk '/^VmRSS/ { print $2 }' /proc/$daemon/status)" \
    "$(ls /proc/$daemon/fd | wc -l)" \
    "$(awk '/^Threads/ { print $2 }' /proc/$daemon/status)" \
    "$(find /dev/shm "/tmp/softfinger-$(id -u)" -name "sf_${instance}_*" 2>/dev/null | wc -l)" \
    "$(echo "$status" | python3 -c 'import json, sys; s = json.load(sys.stdin)
print(s["overruns"], s["telemetry_dropped"], sum(f["setpoints_refused"] for f in s["fingers"]), s["epoch"], sep=",")')" \
    "$(awk '/^RssAnon|^RssFile|^RssShmem/ { printf "%s%s", sep, $2; sep = "," }' /proc/$daemon/status)" \
    >> "$out/soak.csv"
}

echo "t_s,rss_kb,fds,threads,iceoryx2_files,overruns,telemetry_dropped,setpoints_refused,epoch,rss_anon_kb,rss_file_kb,rss_shmem_kb" \
  > "$out/soak.csv"
start=$SECONDS
sample 0
next=$every
while [ $((SECONDS - start)) -lt "$duration" ]; do
  client 2> /dev/null &  # (bash reports each kill on stderr)
  sleep 0.3
  if [ $((SECONDS - start)) -ge "$next" ]; then
    kill -0 $daemon 2>/dev/null || { echo "soak: fingerd died" >&2; break; }
    sample $((SECONDS - start))
    next=$((next + every))
  fi
done
wait $subscribers || true
sleep 11  # the last clients end, and the daemon removes what the killed ones left (every 5 s)
sample $((SECONDS - start))
kill -9 $streamer 2>/dev/null || true
wait $streamer 2>/dev/null || true
kill -TERM $daemon
daemon_code=0
wait $daemon || daemon_code=$?
trap - EXIT

[ "$plot" = 0 ] || "$venv/bin/python" bench/plot_soak.py "$out/soak.csv" "$exits" "$out/soak.png"
python3 - "$out/soak.csv" "$exits" "$out/soak-subscribers.txt" "$daemon_code" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
exits = list(csv.DictReader(open(sys.argv[2])))
kept_up = open(sys.argv[3]).read().split()
field = lambda name: int(kept_up[kept_up.index(name) + 1]) if name in kept_up else None
# Lost while the host kept the reader away long enough to fill its buffer (printed, the host's)
# apart from lost otherwise (a sample the daemon did not deliver: asserted 0).
lost, overflowed = field("lost"), field("overflowed")
undelivered = None if lost is None or overflowed is None else lost - overflowed
# rows[0]: before the churn; rows[1:-1]: during it; rows[-1]: once its last clients are gone.
first, last = rows[0], rows[-1]
churn = rows[1:-1]
first_half = [r for r in churn if float(r["t_s"]) <= float(churn[-1]["t_s"]) / 2] if churn else []
warm_rss = max(int(r["rss_kb"]) for r in first_half or churn or [first])
peak_rss = max(int(r["rss_kb"]) for r in rows)
expected = {"0", "3", "137"}
unexpected = [e for e in exits if e["code"] not in expected]
killed = sum(e["killed"] == "1" for e in exits)
checks = [
    ("RSS flat (at the end within 5 % of the highest sample in the churn's first half)",
     int(last["rss_kb"]) <= 1.05 * warm_rss,
     f'{first["rss_kb"]} kB before, {warm_rss} in the first half, peak {peak_rss}, {last["rss_kb"]} at the end '
     f'(of it heap {first["rss_anon_kb"]} → {last["rss_anon_kb"]}, shared memory '
     f'{first["rss_shmem_kb"]} → {last["rss_shmem_kb"]})'),
    ("fds back to the start's (within 2)", int(last["fds"]) <= int(first["fds"]) + 2, f'{first["fds"]} → {last["fds"]}'),
    ("threads back to the start's (within 2)", abs(int(last["threads"]) - int(first["threads"])) <= 2,
     f'{first["threads"]} → {last["threads"]}'),
    ("iceoryx2 files within 5 of the start", int(last["iceoryx2_files"]) <= int(first["iceoryx2_files"]) + 5,
     f'{first["iceoryx2_files"]} → {last["iceoryx2_files"]}'),
    ("0 telemetry lost by the subscriber that keeps up, but while the host kept it away past its buffer",
     undelivered == 0, " ".join(kept_up)),
    ("0 unexpected exit codes", not unexpected, f"{len(exits)} clients, {killed} killed, unexpected: {unexpected[:5]}"),
    ("the daemon never restarted", len({r["epoch"] for r in rows}) == 1, f'epochs {sorted({r["epoch"] for r in rows})}'),
    ("the daemon stopped cleanly on SIGTERM", sys.argv[4] == "0", f"exit code {sys.argv[4]}"),
]
print(f'soak: {last["t_s"]} s; overruns {last["overruns"]}, telemetry dropped {last["telemetry_dropped"]}, '
      f'refusals {last["setpoints_refused"]}')
failed = 0
for name, ok, detail in checks:
    print(f'{"PASS" if ok else "FAIL"}  {name}: {detail}')
    failed += not ok
sys.exit(1 if failed else 0)
PY
