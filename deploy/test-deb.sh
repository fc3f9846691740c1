#!/usr/bin/env bash
# Builds the softfinger package for amd64 and arm64 and checks it (README "Release"):
# - `dpkg-deb --info` and `--contents` list what is expected of each;
# - the amd64 package installs in a throwaway root (an overlay of this machine's own root, so that
#   nothing here changes), creates the user softfinger in its groups, enables fingerd.service
#   without starting it, passes `fingerd check-config /etc/softfinger/hand.toml`, and purges
#   leaving none of its files.
# Run as root (the overlay mount and the chroot). Usage: deploy/test-deb.sh [--profile PROFILE]
# [--no-build]: the binaries of that cargo profile (default release), built here unless --no-build
# says they are (CI packages those `cargo test` built into target/debug: `--profile dev --no-build`).
# Last line: `N passed, M failed`.
set -euo pipefail
cd "$(dirname "$0")/.."
profile=release no_build=
while [ $# -gt 0 ]; do
  case $1 in
    --profile) profile=$2; shift 2 ;;
    --no-build) no_build=1; shift ;;
    *) echo "test-deb.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
arm64=aarch64-unknown-linux-gnu
passed=0 failed=0
check() { # check NAME COMMAND...: one line per check
  if "${@:2}" >/dev/null 2>&1; then echo "PASS  $1"; passed=$((passed + 1)); else echo "FAIL  $1"; failed=$((failed + 1)); fi
}

command -v cargo-deb >/dev/null || cargo install cargo-deb --locked --version 3.8.0
build() { # build [TARGET...]: the package's binaries, then the package; prints its path
  [ -n "$no_build" ] || cargo build -q --profile "$profile" -p softfinger-daemon -p softfinger-client --bins "$@" >&2
  cargo deb -q --no-build --strip --profile "$profile" -p softfinger-daemon "$@" | tail -1
}
amd64_deb=$(build)
arm64_deb=$(build --target "$arm64")
echo "built $amd64_deb ($(du -h "$amd64_deb" | cut -f1)) and $arm64_deb ($(du -h "$arm64_deb" | cut -f1))"

for deb in "$amd64_deb" "$arm64_deb"; do
  arch=$(dpkg-deb --field "$deb" Architecture)
  info=$(dpkg-deb --info "$deb")
  contents=$(dpkg-deb --contents "$deb")
  check "$arch: Package softfinger" grep -qx " Package: softfinger" <<<"$info"
  check "$arch: depends on libc6 and adduser" grep -Eq "Depends: .*libc6.*adduser|Depends: .*adduser.*libc6" <<<"$info"
  check "$arch: /etc/softfinger/hand.toml is a conffile" grep -qx "/etc/softfinger/hand.toml" \
    < <(dpkg-deb --ctrl-tarfile "$deb" | tar -xO ./conffiles)
  check "$arch: postinst and the systemd scripts" grep -q "postinst" <<<"$info"
  for path in ./usr/bin/fingerd ./usr/bin/fingerctl ./usr/lib/systemd/system/fingerd.service \
    ./usr/lib/udev/rules.d/99-softfinger.rules ./etc/softfinger/hand.toml; do
    check "$arch: contains $path" grep -q " $path\$" <<<"$contents"
  done
done
# An ELF file's machine (bytes 18–19) is 0xb7 for arm64, 0x3e for x86-64.
machine() { dpkg-deb --fsys-tarfile "$1" | tar -xO ./usr/bin/fingerd | od -An -tx1 -j18 -N2 | tr -d ' '; }
check "arm64: fingerd is an arm64 executable" test "$(machine "$arm64_deb")" = b700
check "amd64: fingerd is an x86-64 executable" test "$(machine "$amd64_deb")" = 3e00

# The throwaway root: this machine's root with a copy-on-write layer in memory, dropped at the end.
root=$(mktemp -d /tmp/softfinger-root.XXXXXX)
layer=$(mktemp -d /dev/shm/softfinger-layer.XXXXXX)
mkdir -p "$layer/upper" "$layer/work"
cleanup() {
  for m in dev/pts dev proc sys; do umount "$root/$m" 2>/dev/null || true; done
  umount "$root" 2>/dev/null || true
  rm -rf "$root" "$layer"
}
trap cleanup EXIT
mount -t overlay overlay -o "lowerdir=/,upperdir=$layer/upper,workdir=$layer/work" "$root"
mount --bind /dev "$root/dev"; mount --bind /dev/pts "$root/dev/pts"
mount -t proc proc "$root/proc"; mount -t sysfs sysfs "$root/sys"
in_root() { chroot "$root" "$@"; }
# The machine running this may have an earlier softfinger installed; the throwaway root must not.
in_root sh -c 'dpkg --purge softfinger; rm -f /usr/bin/fingerd /usr/bin/fingerctl' >/dev/null 2>&1 || true
cp "$amd64_deb" "$root/tmp/softfinger.deb"

check "amd64: installs" in_root dpkg -i /tmp/softfinger.deb
check "amd64: the user softfinger in gpio, spi and i2c" sh -c "chroot '$root' id -nG softfinger | tr ' ' '\n' | grep -cx 'gpio\|spi\|i2c' | grep -qx 3"
check "amd64: fingerd.service enabled" test -L "$root/etc/systemd/system/multi-user.target.wants/fingerd.service"
check "amd64: the package never starts fingerd" sh -c "! dpkg-deb --ctrl-tarfile '$amd64_deb' | tar -xO ./postinst | grep -q 'deb-systemd-invoke.*start'"
check "amd64: fingerd check-config /etc/softfinger/hand.toml" in_root fingerd check-config /etc/softfinger/hand.toml
check "amd64: fingerctl runs" in_root fingerctl --version
check "amd64: purges" in_root dpkg --purge softfinger
for path in /usr/bin/fingerd /usr/bin/fingerctl /etc/softfinger/hand.toml /usr/lib/systemd/system/fingerd.service \
  /usr/lib/udev/rules.d/99-softfinger.rules /etc/systemd/system/multi-user.target.wants/fingerd.service; do
  check "amd64: $path gone after the purge" test ! -e "$root$path"
done
check "amd64: dpkg knows no softfinger after the purge" sh -c "! chroot '$root' dpkg -s softfinger"

echo "$passed passed, $failed failed"
[ "$failed" = 0 ]
