#!/usr/bin/env bash
# The workspace's tests on emulated arm64, the Raspberry Pi's architecture (README "Release"):
# - installs the cross toolchain and qemu-user (Debian packages, the rustup target), and registers
#   qemu-aarch64 with binfmt_misc so that the processes the tests spawn (fingerd) run too;
# - builds the tests for aarch64-unknown-linux-gnu and runs them under qemu-aarch64 (the cargo
#   runner of .cargo/config.toml): the unit tests, the daemon over real shared memory, the
#   no-allocation test, fingerctl, the control targets;
# - runs the simulator's scenarios (step, sine, leak; seeds 1–3) on arm64 and on x86-64 and compares
#   their CSVs byte for byte: every figure of every period is bit-identical, or this fails.
# Not run here: the simulator sweeps of softfinger-tests' robustness and commissioning tests (4.6
# minutes under the emulator; ignored on aarch64, and the byte comparison covers the simulator), the
# Zenoh bridge (zenoh's build for arm64), the Python client and the soak. The kernel-device tests
# on an arm64 kernel are tests/kernel/run.sh --arch arm64.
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
# The same packages as the x86-64 run: one feature resolution, so the later builds for arm64 (the
# simulator below, the kernel tests of tests/kernel/run.sh --arch arm64) reuse these artifacts.
tests=(--workspace --all-targets --exclude softfinger-zenoh)
step "arm64 build of the tests" cargo test --target "$target" "${tests[@]}" --no-run
# One test at a time: under the emulator one fingerd's SCHED_FIFO loop and comms thread take about
# 1.3 of the two cores, so two daemons at once starve the tests' own clients (a lease lapsed, a
# setpoint aged past 1 s before the daemon took it). (An environment variable: the benchmarks'
# binaries take no --test-threads.)
step "arm64 tests under qemu-aarch64" env RUST_TEST_THREADS=1 cargo test --target "$target" "${tests[@]}"

# The simulator on both architectures, the same binaries' profile (test: optimised).
cargo build -q --profile test -p softfinger-daemon --bin fingerd
cargo build -q --profile test -p softfinger-daemon --bin fingerd --target "$target"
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
