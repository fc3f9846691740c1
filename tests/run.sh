#!/usr/bin/env bash
# The test command (README "Run the tests"): the Rust tests of the workspace but the Zenoh bridge's
# (the control core and the daemon in virtual time, where precision is asserted; the daemon over
# iceoryx2 and fingerctl in wall time, where protocol and liveness are), the Python client against
# a real fingerd, and a minute of the soak. Runs as a normal user (where SCHED_FIFO or memory
# locking is refused, the daemons warn and run on), needs no QEMU and no root; Python 3.9+ with venv
# and PyPI for the Python stage. Prints each stage's wall time; the last line is `N passed, M
# failed` (stages). The lanes that need root, apt or an emulator are .ci/run's.
#
#   tests/run.sh                  the stages rust, python and soak
#   tests/run.sh zenoh            the Zenoh bridge: its Rust tests and the Python sessions through it
#                                 (zenoh's build takes minutes: .ci/run runs it as a stage of its own)
#   tests/run.sh rust python      only those stages
set -uo pipefail
cd "$(dirname "$0")/.."

stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(rust python soak)
for stage in "${stages[@]}"; do
  case "$stage" in rust | python | soak | zenoh) ;; *) echo "usage: tests/run.sh [rust] [python] [soak] [zenoh]" >&2; exit 2 ;; esac
done

passed=0 failed=0 summary=()
stage() { # stage NAME COMMAND...
  local start=$SECONDS
  echo "=== $1 ($(date +%T))"
  if "${@:2}"; then
    passed=$((passed + 1)); summary+=("PASS  $1  $((SECONDS - start)) s")
  else
    failed=$((failed + 1)); summary+=("FAIL  $1  $((SECONDS - start)) s")
  fi
  echo "=== $1: $((SECONDS - start)) s"
}
begun=$SECONDS
# The Python venv (PyPI's packages, downloaded and unpacked) is made while cargo builds, on the
# CPU time the build leaves (SCHED_IDLE); the Python stages wait for it.
venv_job=
if [[ " ${stages[*]} " =~ " python " || " ${stages[*]} " =~ " zenoh " ]]; then
  mkdir -p target
  idle=(); command -v chrt >/dev/null && idle=(chrt -i 0)
  "${idle[@]}" client/python/run-tests.sh --venv > target/python-venv.log 2>&1 &
  venv_job=$!
fi
venv_ready() { # the venv's job, once (its failure shows, and the stage makes the venv itself)
  [ -n "$venv_job" ] || return 0
  wait "$venv_job" || { echo "making the Python venv failed:"; cat target/python-venv.log; }
  venv_job=
}
for s in "${stages[@]}"; do
  case "$s" in
    # One build of the test profile for everything: the Python stage and the soak use its binaries.
    # The default targets (examples built as programs: some tests run them), then the benchmarks
    # once each, in the one selection of tests/cargo-test.sh.
    rust) stage "rust: cargo test" sh -c "tests/cargo-test.sh && tests/cargo-test.sh --benches" ;;
    python) venv_ready; stage "python: the Python client against fingerd" client/python/run-tests.sh ;;
    soak) stage "soak: one minute of client churn" env SOAK_PROFILE=test bench/soak.sh 60 ;;
    zenoh)
      stage "zenoh: the bridge's Rust tests" cargo test -p softfinger-zenoh
      venv_ready
      stage "zenoh: Python sessions through the bridge" client/python/run-tests.sh --zenoh
      ;;
  esac
done
printf '%s\n' "${summary[@]}"
echo "tests/run.sh took $((SECONDS - begun)) s"
echo "$passed passed, $failed failed"
[ "$failed" = 0 ]
