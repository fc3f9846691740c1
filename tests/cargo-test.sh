#!/usr/bin/env bash
# `cargo test` of the workspace but the Zenoh bridge, in the test profile, with the arguments given
# (`--no-run`, `--features softfinger-tests/kernel-devices`, a test's name): the one selection of
# packages that tests/run.sh's Rust stage, the Python client's tests, the soak and the x86-64 kernel
# tests build through, so that after the first nothing is built again (another selection resolves
# the dependencies' features anew and builds some of them, and the daemon, twice).
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo test --workspace --exclude softfinger-zenoh "$@"
