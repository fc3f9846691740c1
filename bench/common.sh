# What the bench scripts share (sourced, from the repository's root): the release builds, a Python
# venv with the packages they name, Debian packages they need, and fingerd on a copy of
# config/sim.toml with its loop pinned to CPU 0.

out=bench/out
mkdir -p "$out"
cargo build --release -q -p softfinger-daemon --bin fingerd
cargo build --release -q -p fingerctl --bin fingerctl
cargo build --release -q -p softfinger-client --example loop_figures --features figures
venv=target/python-venv

# bench_python PACKAGE...: the venv, with these PyPI packages.
bench_python() {
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check "$@"
}

# bench_apt COMMAND PACKAGE: installs PACKAGE unless COMMAND is there.
bench_apt() {
  command -v "$1" >/dev/null || { apt-get update -qq; DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$2" >/dev/null; }
}

# bench_fingerd INSTANCE LOG: starts fingerd (its pid in $daemon) and waits for its services.
bench_fingerd() {
  sed 's/^\[loop\]$/[loop]\ncpu = 0/' config/sim.toml > "$out/bench.toml"
  ./target/release/fingerd run --config "$out/bench.toml" --instance "$1" 2> "$2" &
  daemon=$!
  for _ in $(seq 100); do ./target/release/fingerctl --instance "$1" status >/dev/null 2>&1 && break; sleep 0.1; done
}
