#!/usr/bin/env bash
# The arm64 build that the arm64 lanes share, in the test profile (README "Release"): fingerd and
# fingerctl (the simulator's comparison, the package), the daemon's tests in virtual time, over
# shared memory and without allocation with their helper programs, and the kernel-device tests
# with theirs. One selection, so that tests/arm64/run.sh, tests/kernel/run.sh --arch arm64 and
# deploy/test-deb.sh --arm64-root find every binary built once. Cross-links with Debian's
# gcc-aarch64-linux-gnu (tests/arm64/emulator.sh installs it). Writes the test executables, a
# line `NAME PATH` each, to target/aarch64-unknown-linux-gnu/test-binaries.txt.
set -euo pipefail
cd "$(dirname "$0")/../.."
target=aarch64-unknown-linux-gnu
list=target/$target/test-binaries.txt
mkdir -p "target/$target"
# The packages and features of both commands are the same: another selection resolves the
# dependencies' features anew and builds the daemon's crate a second time (150 s).
selection=(--profile test --target "$target" -p softfinger-daemon -p fingerctl -p softfinger-tests
  --features softfinger-tests/kernel-devices)
cargo test --no-run --message-format=json "${selection[@]}" \
  --test virtual_time --test daemon --test no_alloc --test fingerctl --test kernel \
  | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["kind"] == ["test"]:
        print(m["target"]["name"], m["executable"])
    elif m.get("reason") == "compiler-message" and m["message"].get("level") == "error":
        print(m["message"]["rendered"], file=sys.stderr)' >"$list.part"
mv "$list.part" "$list"
# The helper programs the tests start (the daemon's examples).
cargo build -q "${selection[@]}" --examples
