#!/usr/bin/env bash
# What can differ by architecture, on emulated arm64 (the Raspberry Pi's; README "Release"):
# - installs the cross toolchain and qemu-user (Debian packages, the rustup target), and registers
#   qemu-aarch64 with binfmt_misc so that the processes the tests spawn (fingerd) run too;
# - builds the arm64 binaries of every arm64 lane (tests/arm64/build.sh);
# - runs under qemu-aarch64 the daemon's tests in virtual time (the same bounds as on x86-64), over
#   real shared memory with SCHED_FIFO (protocol and liveness) and without allocation;
# - runs the simulator's scenarios (step, sine, leak; seeds 1–3) on arm64 and on x86-64 and compares
#   their CSVs byte for byte: every figure of every period is bit-identical, or this fails.
# The rest of the suite is architecture-independent logic over that bit-identical simulator and
# runs on x86-64 only; the drivers' ioctls on an arm64 kernel are tests/kernel/run.sh --arch arm64.
# Run as root. Last line: `N passed, M failed`.
set -euo pipefail
cd "$(dirname "$0")/../.."
source tests/arm64/emulator.sh
target=$arm64_target
export QEMU_LD_PREFIX=/usr/aarch64-linux-gnu

passed=0 failed=0
step() { # step NAME COMMAND...
  local start=$SECONDS
  if "${@:2}"; then
    echo "PASS  $1 ($((SECONDS - start)) s)"; passed=$((passed + 1))
  else
    echo "FAIL  $1 ($((SECONDS - start)) s)"; failed=$((failed + 1))
  fi
}
step "arm64 build" tests/arm64/build.sh
# One test at a time: under the emulator one fingerd's SCHED_FIFO loop and comms thread take about
# 1.3 of the two cores, so two daemons at once starve the tests' own clients.
binary() { awk -v name="$1" '$1 == name { print $2 }' "target/$target/test-binaries.txt"; }
for test in virtual_time daemon no_alloc; do
  step "arm64 $test under qemu-aarch64" "$(binary "$test")" -q --test-threads=1
done

# The simulator on both architectures, the same profile's binaries (test: the daemon optimised);
# the x86-64 fingerd as the tests build it (after tests/run.sh, nothing is built).
tests/cargo-test.sh -q --no-run
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
same() { # same SCENARIO SEED
  for arch in x86-64 arm64; do
    local bin=target/debug/fingerd
    [ "$arch" = arm64 ] && bin=target/$target/debug/fingerd
    "$bin" simulate --scenario "$1" --seed "$2" --out "$out/$arch" | tail -1 | sed 's/"csv":"[^"]*",//; s/"png":"[^"]*",//' >"$out/$arch.json"
  done
  cmp "$out/x86-64/$1.csv" "$out/arm64/$1.csv" && cmp "$out/x86-64.json" "$out/arm64.json"
}
for scenario in step sine leak; do
  for seed in 1 2 3; do
    step "simulate $scenario seed $seed: arm64 and x86-64 bit-identical" same "$scenario" "$seed"
  done
done
echo "$passed passed, $failed failed"
[ "$failed" = 0 ]
