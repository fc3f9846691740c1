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
# minutes under the emulator; the byte comparison covers the simulator), the Zenoh bridge (zenoh's
# build for arm64), the Python client, the soak and the kernel-device tests.
# Run as root. Last line: `N passed, M failed`.
set -euo pipefail
cd "$(dirname "$0")/../.."
target=aarch64-unknown-linux-gnu

if ! command -v aarch64-linux-gnu-gcc >/dev/null || ! command -v qemu-aarch64-static >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc-aarch64-linux-gnu libc6-dev-arm64-cross \
    qemu-user-static binfmt-support >/dev/null
fi
rustup target list --installed | grep -qx "$target" || rustup target add "$target"
[ -e /proc/sys/fs/binfmt_misc/register ] || mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc
[ -e /proc/sys/fs/binfmt_misc/qemu-aarch64 ] || update-binfmts --enable qemu-aarch64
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
tests=(--workspace --all-targets --exclude softfinger-zenoh --exclude softfinger-tests)
step "arm64 build of the tests" cargo test --target "$target" "${tests[@]}" --no-run
step "arm64 build of the control targets" cargo test --target "$target" -p softfinger-tests --test targets --no-run
step "arm64 tests under qemu-aarch64" cargo test --target "$target" "${tests[@]}"
step "arm64 control targets under qemu-aarch64" cargo test --target "$target" -p softfinger-tests --test targets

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
