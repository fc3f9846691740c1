#!/usr/bin/env bash
# The access model of docs/access.md with throwaway users, as root, both ways round:
# - fingerd as a service user (in the groups softfinger and softfinger-watch) serving a member of
#   softfinger (commands and watches), one of softfinger-watch (watches; its commands refused,
#   named), one of neither (refused, the groups named), root (may always vent) and the service
#   user itself (over iceoryx2); fingerctl and the Python client each; no file of the instance
#   writable by others while it runs, none of them left after a SIGTERM;
# - the daemon refusing to start, named, on a node counter, a socket or an iceoryx2 folder that
#   another user made, and `fingerd clean` (root's, before the unit starts the daemon) removing
#   such files from /dev/shm;
# - fingerd as root, reached by the members and the service user, refusing the outsider.
# The groups are made if missing (and removed after, if made here); the users always, and removed
# after. Needs the debug build of fingerd and fingerctl (tests/run.sh makes it) and PyPI for the
# Python client's venv (/usr/bin/python3). Last line: `N passed, M failed`.
set -euo pipefail
cd "$(dirname "$0")/../.."
[ "$(id -u)" = 0 ] || { echo "tests/access/run.sh: run as root (it makes users)" >&2; exit 2; }
source tests/check.sh
# says EXIT TEXT COMMAND...: the command exits EXIT and prints TEXT.
says() {
  local out status=0
  out=$("${@:3}" 2>&1) || status=$?
  [ "$status" = "$1" ] && grep -qF -- "$2" <<<"$out" || { echo "exit $status, wanted $1 and \"$2\": $out"; return 1; }
}

work=$(mktemp -d /tmp/softfinger-access.XXXXXX)
chmod 755 "$work"
made_groups=() users=(sfacc-daemon sfacc-commander sfacc-watcher sfacc-outsider)
daemon_pid=
cleanup() {
  [ -z "$daemon_pid" ] || kill -KILL "$daemon_pid" 2>/dev/null || true
  for u in "${users[@]}"; do
    pkill -KILL -u "$u" 2>/dev/null || true
    userdel "$u" 2>/dev/null || true
  done
  for g in "${made_groups[@]}"; do groupdel "$g" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
for g in softfinger softfinger-watch; do
  getent group "$g" >/dev/null || { groupadd "$g"; made_groups+=("$g"); }
done
for u in "${users[@]}"; do userdel "$u" 2>/dev/null || true; done
useradd -M -s /usr/sbin/nologin -G softfinger,softfinger-watch sfacc-daemon
useradd -M -s /usr/sbin/nologin -G softfinger sfacc-commander
useradd -M -s /usr/sbin/nologin -G softfinger-watch sfacc-watcher
useradd -M -s /usr/sbin/nologin sfacc-outsider

# The programs where every user may run them, and the Python client in a venv of Debian's Python.
install -m 755 target/debug/fingerd target/debug/fingerctl "$work/"
if ! /usr/bin/python3 -m venv "$work/venv" 2>/dev/null; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
  /usr/bin/python3 -m venv "$work/venv"
fi
"$work/venv/bin/python" -m pip install -q --disable-pip-version-check iceoryx2==0.10.0 ./client/python
chmod -R a+rX "$work"
cat > "$work/client.py" <<'EOF'
"""as USER: connect, read the status, set index, read telemetry; prints what happened."""
import itertools, sys
import softfinger
try:
    hand = softfinger.connect(sys.argv[1])
    hand.status()
    n = sum(1 for _ in itertools.islice(hand.telemetry(), 100))
    print(f"watched {n} samples")
    hand.set("index", 20.0)
    print("commanded")
except softfinger.Refused as e:
    print(f"refused {e.code}: {e.reason}")
except softfinger.NotAMember as e:
    print(f"not a member: {e}")
EOF

# as USER COMMAND...: COMMAND as USER, with the test's socket folder.
as() { runuser -u "$1" -- env SOFTFINGER_SOCKET_DIR="$sockets" "${@:2}"; }
ctl() { as "$1" "$work/fingerctl" --instance "$instance" "${@:2}"; }
py() { as "$1" "$work/venv/bin/python" "$work/client.py" "$instance"; }
# start USER: fingerd of USER on the instance, in the background; waits until its command socket
# is there. Not in a subshell (`check`'s): the daemon's pid is kept for `stop`.
start() {
  runuser -u "$1" -- env SOFTFINGER_SOCKET_DIR="$sockets" "$work/fingerd" run --instance "$instance" \
    > "$work/fingerd.log" 2>&1 &
  daemon_pid=$!
  for _ in $(seq 100); do
    [ -S "$sockets/$instance.command" ] && return 0
    kill -0 "$daemon_pid" 2>/dev/null || break
    sleep 0.05
  done
  echo "fingerd of $1 did not open its gate:"; cat "$work/fingerd.log"; return 1
}
started() { [ -S "$sockets/$instance.command" ] && kill -0 "$daemon_pid" || { cat "$work/start.out"; return 1; }; }
stop() { [ -z "$daemon_pid" ] || { kill -TERM "$daemon_pid"; wait "$daemon_pid" || true; daemon_pid=; }; }
# refuses_start USER TEXT: fingerd of USER exits at once, non-zero, saying TEXT.
refuses_start() {
  local status=0
  runuser -u "$1" -- env SOFTFINGER_SOCKET_DIR="$sockets" timeout 10 "$work/fingerd" run --instance "$instance" \
    > "$work/refused.log" 2>&1 || status=$?
  [ "$status" != 0 ] && [ "$status" != 124 ] && grep -qF -- "$2" "$work/refused.log" \
    || { echo "exit $status: $(cat "$work/refused.log")"; return 1; }
}
instance_files() { find /dev/shm -maxdepth 1 -name "sf_${instance}_*" "$@"; }
nothing_writable_by_others() {
  local found
  found=$( (instance_files -perm -o+w; find "$sockets" "/tmp/softfinger-$(id -u sfacc-daemon)" -perm -o+w) 2>/dev/null)
  [ -z "$found" ] || { echo "writable by others: $found"; return 1; }
}

echo "--- fingerd as the service user"
instance=access$$ sockets=$work/run
install -d -m 755 -o sfacc-daemon "$sockets"
start sfacc-daemon > "$work/start.out" 2>&1 || true
check "the daemon starts as its user" started
check "the command socket is for group softfinger, 0660" \
  test "$(stat -c '%A %U %G' "$sockets/$instance.command")" = "srw-rw---- sfacc-daemon softfinger"
check "the watch socket is for group softfinger-watch, 0660" \
  test "$(stat -c '%A %U %G' "$sockets/$instance.watch")" = "srw-rw---- sfacc-daemon softfinger-watch"
check "no file of the instance is writable by others" nothing_writable_by_others
check "a commander sets" ctl sfacc-commander set index 30
check "a commander vents every finger" ctl sfacc-commander vent --all
check "a commander records" ctl sfacc-commander record --duration-s 0.3 --out /dev/null
check "a commander, from Python, watches and commands" says 0 "commanded" py sfacc-commander
check "a watcher reads the status" ctl sfacc-watcher status
check "a watcher records" ctl sfacc-watcher record --duration-s 0.3 --out /dev/null
check "a watcher's set is refused, the group named" says 3 "join group softfinger to command" ctl sfacc-watcher set index 30
check "a watcher's vent is refused" says 3 "only watches" ctl sfacc-watcher vent --all
check "a watcher, from Python, watches and is refused" says 0 "refused 12" py sfacc-watcher
check "an outsider is refused, the groups named" \
  says 7 "join group softfinger to command it, or softfinger-watch to watch it" ctl sfacc-outsider status
check "an outsider cannot vent" says 7 "permission denied" ctl sfacc-outsider vent --all
check "an outsider, from Python, is told the groups" says 0 "not a member" py sfacc-outsider
check "root may always vent" ctl root vent --all
# 32 idle watchers (the most a socket serves) hold every watch connection.
as sfacc-watcher "$work/venv/bin/python" -c "
import socket, sys, time
held = [socket.socket(socket.AF_UNIX) for _ in range(32)]
for s in held: s.connect(sys.argv[1])
print('holding', flush=True); time.sleep(30)" "$sockets/$instance.watch" > "$work/holders.out" 2>&1 &
holders=$!
for _ in $(seq 100); do grep -q holding "$work/holders.out" 2>/dev/null && break; sleep 0.05; done
sleep 0.1
check "with every watch connection held, another watcher is told the limit" \
  says 8 "too many gate connections on one socket" ctl sfacc-watcher status
check "with every watch connection held, a commander still vents" ctl sfacc-commander vent --all
kill "$holders" 2>/dev/null; wait "$holders" 2>/dev/null || true
check "the service user itself reads the status (iceoryx2)" ctl sfacc-daemon status
check "still nothing writable by others" nothing_writable_by_others
counter=$(instance_files -name '*_node.*.global_mgmt' -printf '%f\n' | head -1)
check "the node counter is the daemon user's alone" test "$(stat -c %a "/dev/shm/$counter")" = 600
stop
check "after SIGTERM its sockets are gone" test ! -e "$sockets/$instance.command" -a ! -e "$sockets/$instance.watch"
check "after SIGTERM no file of the instance is left in /dev/shm" test -z "$(instance_files)"

echo "--- files another user made"
runuser -u sfacc-outsider -- sh -c "head -c 16 /dev/zero > /dev/shm/$counter"
check "a node counter of another user's: refused, named" refuses_start sfacc-daemon "$counter: belongs to uid $(id -u sfacc-outsider)"
check "fingerd clean, as another user, cannot remove it" \
  says 1 "run this as root" as sfacc-daemon "$work/fingerd" clean --instance "$instance" --owner sfacc-daemon
check "fingerd clean, as root, removes it" \
  says 0 "removed /dev/shm/$counter (uid $(id -u sfacc-outsider))" "$work/fingerd" clean --instance "$instance" --owner sfacc-daemon
start sfacc-daemon > "$work/start.out" 2>&1 || true
check "then the daemon starts" started
stop
install -m 600 -o sfacc-outsider /dev/null "$sockets/$instance.command"
check "a socket of another user's: refused, named" refuses_start sfacc-daemon "$instance.command: belongs to uid $(id -u sfacc-outsider)"
rm -f "$sockets/$instance.command"
root_path=/tmp/softfinger-$(id -u sfacc-daemon)
rm -rf "$root_path" && install -d -m 755 -o sfacc-outsider "$root_path"
check "an iceoryx2 folder of another user's: refused, named" refuses_start sfacc-daemon "$root_path: belongs to uid"
rm -rf "$root_path"

echo "--- fingerd as root"
instance=accessroot$$ sockets=$work/rootrun
install -d -m 755 "$sockets"
start root > "$work/start.out" 2>&1 || true
check "the daemon starts as root" started
check "a commander sets" ctl sfacc-commander set index 30
check "a watcher reads the status" ctl sfacc-watcher status
check "a watcher's set is refused" says 3 "join group softfinger" ctl sfacc-watcher set index 30
check "the service user, a member of both, commands" ctl sfacc-daemon set index 10
check "an outsider is refused" says 7 "join group softfinger" ctl sfacc-outsider status
stop
check "after SIGTERM no file of the instance is left in /dev/shm" test -z "$(instance_files)"

checks_done
