#!/usr/bin/env bash
# The Python client's tests against a real fingerd: builds fingerd, makes a venv (target/python-venv)
# with iceoryx2 0.10.0, numpy, pytest and mypy from PyPI, installs the package from client/python,
# checks its types (mypy --strict) and runs its pytest suite.
# Usage: client/python/run-tests.sh [pytest arguments]
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build -q -p softfinger-daemon --bin fingerd
venv=target/python-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv" 2>/dev/null || {
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
    python3 -m venv "$venv"
  }
fi
pip=("$venv/bin/python" -m pip install -q --disable-pip-version-check)
"${pip[@]}" iceoryx2==0.10.0 numpy pytest mypy
"${pip[@]}" --force-reinstall --no-deps ./client/python
cd client/python
# iceoryx2 ships no type stubs: its calls are unchecked, everything of the package is.
"$OLDPWD/$venv/bin/python" -m mypy --strict --ignore-missing-imports --no-error-summary src
SOFTFINGER_FINGERD="$OLDPWD/target/debug/fingerd" "$OLDPWD/$venv/bin/python" -m pytest -q -p no:cacheprovider tests "$@"
