#!/usr/bin/env bash
# The Python client's tests against a real fingerd: builds fingerd, makes a venv (target/python-venv)
# with iceoryx2 0.10.0, numpy, pytest, mypy and mcap from PyPI, installs the package from
# client/python, checks its types (mypy --strict) and runs its pytest suite (which also reads a
# `fingerctl record` MCAP file back with PyPI's mcap reader, speaks Foxglove's WebSocket
# protocol to `fingerctl foxglove` on PyPI's websockets, and reaches the hand through
# `softfinger-zenoh` from sessions of PyPI's eclipse-zenoh).
# Usage: client/python/run-tests.sh [--zenoh] [pytest arguments]: without --zenoh the Zenoh
# bridge's tests (tests/test_zenoh.py) are left out and the bridge is not built; with it, they are
# all that runs (tests/run.sh's python and zenoh stages). `client/python/run-tests.sh --venv` only
# makes the venv and installs the package (tests/run.sh does it while cargo builds).
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/python-venv
make_venv() {
  mkdir -p target
  if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv" 2>/dev/null || {
      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
      python3 -m venv "$venv"
    }
  fi
  local pip=("$venv/bin/python" -m pip install -q --disable-pip-version-check)
  "${pip[@]}" iceoryx2==0.10.0 numpy pytest mypy mcap websockets eclipse-zenoh==1.10.2 rosbags
  "${pip[@]}" --force-reinstall --no-deps ./client/python
}
if [ "${1:-}" = --venv ]; then
  make_venv
  exit
fi
# fingerd and fingerctl as the Rust tests build them (after tests/run.sh's Rust stage, nothing is built).
tests/cargo-test.sh -q --no-run
selection=(--ignore=tests/test_zenoh.py)
if [ "${1:-}" = --zenoh ]; then
  shift
  cargo build -q --profile test -p softfinger-zenoh --bin softfinger-zenoh
  selection=(tests/test_zenoh.py)
fi
# openssl makes the certificates of the Zenoh bridge's TLS test.
command -v openssl >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openssl >/dev/null; }
# Made by tests/run.sh while cargo built, if it ran first (the package is installed again: cheap).
make_venv
cd client/python
# iceoryx2 ships no type stubs: its calls are unchecked, everything of the package is.
"$OLDPWD/$venv/bin/python" -m mypy --strict --ignore-missing-imports --no-error-summary src examples
SOFTFINGER_FINGERD="$OLDPWD/target/debug/fingerd" SOFTFINGER_FINGERCTL="$OLDPWD/target/debug/fingerctl" \
  "$OLDPWD/$venv/bin/python" -m pytest -q -p no:cacheprovider "${selection[@]}" "$@"
