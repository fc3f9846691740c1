#!/usr/bin/env bash
# Builds the softfinger package for amd64 and arm64 and checks it (README "Release"):
# - `dpkg-deb --info` and `--contents` list what is expected of each;
# - the amd64 package installs in a throwaway root (an overlay of this machine's own root, so that
#   nothing here changes), creates the user softfinger in its groups, enables fingerd.service
#   without starting it, passes `fingerd check-config /etc/softfinger/hand.toml`, and purges
#   leaving none of its files; then it installs it again, edits hand.toml, upgrades it with apt to
#   the same binaries as revision 2 and rolls it back with apt, checking each time the version, the
#   edit kept, the unit still enabled and check-config, and purges it;
# - with --arm64-root, the same install, checks and purge for the arm64 package in an arm64 Debian
#   root (debootstrap's minbase of this machine's release, made once into target/arm64-root/ and
#   kept, then used under a throwaway overlay), its programs run by qemu-aarch64 through binfmt_misc.
# Run as root (the overlay mount and the chroot). Usage: deploy/test-deb.sh [--profile PROFILE]
# [--no-build] [--arm64-root]: the binaries of that cargo profile (default release), built here
# unless --no-build says they are (CI packages those `cargo test` built into target/debug:
# `--profile dev --no-build`). Last line: `N passed, M failed`. `deploy/test-deb.sh --tool` only
# installs cargo-deb (if it is missing) and exits; `--make-arm64-root` only makes the arm64 root
# (if it is missing) and exits.
set -euo pipefail
cd "$(dirname "$0")/.."
profile=release no_build= arm64_root=
install_tool() { command -v cargo-deb >/dev/null || cargo install -q cargo-deb --locked --version 3.8.0; }
arm64_base=target/arm64-root/$(. /etc/os-release && echo "$VERSION_CODENAME")
make_arm64_root() { # the arm64 root, unless it is there
  source tests/arm64/emulator.sh
  [ ! -x "$arm64_base/bin/sh" ] || return 0
  command -v debootstrap >/dev/null || DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
  rm -rf "$arm64_base.part" && mkdir -p "$(dirname "$arm64_base")"
  debootstrap --arch=arm64 --variant=minbase "$(basename "$arm64_base")" "$arm64_base.part" http://deb.debian.org/debian >&2
  mv "$arm64_base.part" "$arm64_base"
}
while [ $# -gt 0 ]; do
  case $1 in
    --tool) install_tool; exit ;;
    --make-arm64-root) make_arm64_root; exit ;;
    --profile) profile=$2; shift 2 ;;
    --no-build) no_build=1; shift ;;
    --arm64-root) arm64_root=1; shift ;;
    *) echo "test-deb.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
arm64=aarch64-unknown-linux-gnu
# What the package installs that the checks look at: the conffile, and the link that enables the unit.
conffile=/etc/softfinger/hand.toml
enabled_link=/etc/systemd/system/multi-user.target.wants/fingerd.service
source tests/check.sh

install_tool
compile() { # compile [--target TARGET]: the package's binaries, unless --no-build
  [ -n "$no_build" ] || cargo build -q --profile "$profile" -p softfinger-daemon -p fingerctl --bins "$@" >&2
}
pack() { # pack [CARGO-DEB OPTION...]: the package of the binaries built; prints its path
  cargo deb -q --no-build --strip --profile "$profile" -p softfinger-daemon "$@" | tail -1
}
compile
# The amd64 binaries as a later revision too, to upgrade to and roll back from. It is made first and
# moved out of target/debian: cargo-deb removes a package's other versions when it writes one.
next=$(pack --deb-revision 2)
mkdir -p target/debian-next && amd64_next=target/debian-next/$(basename "$next") && mv "$next" "$amd64_next"
amd64_deb=$(pack)
compile --target "$arm64"
arm64_deb=$(pack --target "$arm64")
echo "built $amd64_deb ($(du -h "$amd64_deb" | cut -f1)) and $arm64_deb ($(du -h "$arm64_deb" | cut -f1))"

for deb in "$amd64_deb" "$arm64_deb"; do
  arch=$(dpkg-deb --field "$deb" Architecture)
  info=$(dpkg-deb --info "$deb")
  contents=$(dpkg-deb --contents "$deb")
  check "$arch: Package softfinger" grep -qx " Package: softfinger" <<<"$info"
  check "$arch: depends on libc6 and adduser" grep -Eq "Depends: .*libc6.*adduser|Depends: .*adduser.*libc6" <<<"$info"
  check "$arch: $conffile is a conffile" grep -qx "$conffile" \
    < <(dpkg-deb --ctrl-tarfile "$deb" | tar -xO ./conffiles)
  check "$arch: postinst and the systemd scripts" grep -q "postinst" <<<"$info"
  for path in ./usr/bin/fingerd ./usr/bin/fingerctl ./usr/lib/systemd/system/fingerd.service \
    ./usr/lib/udev/rules.d/99-softfinger.rules ".$conffile"; do
    check "$arch: contains $path" grep -q " $path\$" <<<"$contents"
  done
done
# An ELF file's machine (bytes 18–19) is 0xb7 for arm64, 0x3e for x86-64.
machine() { dpkg-deb --fsys-tarfile "$1" | tar -xO ./usr/bin/fingerd | od -An -tx1 -j18 -N2 | tr -d ' '; }
check "arm64: fingerd is an arm64 executable" test "$(machine "$arm64_deb")" = b700
check "amd64: fingerd is an x86-64 executable" test "$(machine "$amd64_deb")" = 3e00

# A throwaway root: LOWER (this machine's root, or the arm64 one) with a copy-on-write layer in
# memory, dropped at the end.
throwaways=()
cleanup() {
  for t in "${throwaways[@]}"; do
    for m in dev/pts dev proc sys ""; do umount "${t%:*}/$m" 2>/dev/null || true; done
    rm -rf "${t%:*}" "${t#*:}"
  done
}
trap cleanup EXIT
throwaway() { # throwaway LOWER: mounts the root at $root
  root=$(mktemp -d /tmp/softfinger-root.XXXXXX)
  local layer
  layer=$(mktemp -d /dev/shm/softfinger-layer.XXXXXX)
  throwaways+=("$root:$layer")
  mkdir -p "$layer/upper" "$layer/work"
  mount -t overlay overlay -o "lowerdir=$1,upperdir=$layer/upper,workdir=$layer/work" "$root"
  mount --bind /dev "$root/dev"; mount --bind /dev/pts "$root/dev/pts"
  mount -t proc proc "$root/proc"; mount -t sysfs sysfs "$root/sys"
}
in_root() { chroot "$root" "$@"; }

installs() { # installs ARCH DEB: installs, checks and purges the package in $root
  local arch=$1 deb=$2
  cp "$deb" "$root/tmp/softfinger.deb"
  check "$arch: installs" in_root dpkg -i /tmp/softfinger.deb
  check "$arch: the user softfinger in gpio, spi, i2c and softfinger-watch" sh -c "chroot '$root' id -nG softfinger | tr ' ' '\n' | grep -cx 'gpio\|spi\|i2c\|softfinger-watch' | grep -qx 4"
  check "$arch: fingerd.service enabled" test -L "$root$enabled_link"
  check "$arch: the package never starts fingerd" sh -c "! dpkg-deb --ctrl-tarfile '$deb' | tar -xO ./postinst | grep -q 'deb-systemd-invoke.*start'"
  check "$arch: fingerd check-config $conffile" in_root fingerd check-config "$conffile"
  check "$arch: fingerctl runs" in_root fingerctl --version
  purges "$arch"
}

purges() { # purges ARCH: purges the package from $root and checks that nothing of it is left
  local arch=$1 path
  check "$arch: purges" in_root dpkg --purge softfinger
  for path in /usr/bin/fingerd /usr/bin/fingerctl "$conffile" /usr/lib/systemd/system/fingerd.service \
    /usr/lib/udev/rules.d/99-softfinger.rules "$enabled_link"; do
    check "$arch: $path gone after the purge" test ! -e "$root$path"
  done
  check "$arch: dpkg knows no softfinger after the purge" sh -c "! chroot '$root' dpkg -s softfinger"
}

local_edit="# a local edit, kept by upgrades and roll backs"
# upgrades ARCH OLD NEW: README "Release"'s upgrade and roll back with apt, in $root. A local edit of
# hand.toml survives both, the unit stays enabled, and the configuration passes check-config.
upgrades() {
  local arch=$1 old=$2 new=$3
  cp "$old" "$root/tmp/softfinger-old.deb"
  cp "$new" "$root/tmp/softfinger-new.deb"
  check "$arch: installs $(dpkg-deb --field "$old" Version) to upgrade from" in_root dpkg -i /tmp/softfinger-old.deb
  echo "$local_edit" >> "$root$conffile"
  check "$arch: apt install upgrades" in_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q \
    /tmp/softfinger-new.deb </dev/null
  kept "$arch" "$(dpkg-deb --field "$new" Version)"
  check "$arch: apt install --allow-downgrades rolls back" in_root env DEBIAN_FRONTEND=noninteractive \
    apt-get install -y -q --allow-downgrades /tmp/softfinger-old.deb </dev/null
  kept "$arch" "$(dpkg-deb --field "$old" Version)"
  purges "$arch"
}

kept() { # kept ARCH VERSION: what must hold in $root after an upgrade or a roll back to VERSION
  local arch=$1 version=$2
  check "$arch: $version installed" test "$(in_root dpkg-query -W -f '${Version}' softfinger)" = "$version"
  check "$arch: the local edit of hand.toml kept at $version" grep -qx "$local_edit" "$root$conffile"
  check "$arch: fingerd.service still enabled at $version" \
    test -L "$root$enabled_link"
  check "$arch: fingerd check-config of the edited hand.toml at $version" \
    in_root fingerd check-config "$conffile"
}

throwaway /
# The machine running this may have an earlier softfinger installed; the throwaway root must not.
in_root sh -c 'dpkg --purge softfinger; rm -f /usr/bin/fingerd /usr/bin/fingerctl' >/dev/null 2>&1 || true
installs amd64 "$amd64_deb"
upgrades amd64 "$amd64_deb" "$amd64_next"

if [ -n "$arm64_root" ]; then
  make_arm64_root
  throwaway "$(realpath "$arm64_base")"
  check "arm64: the root runs arm64 programs" test "$(in_root uname -m)" = aarch64
  installs arm64 "$arm64_deb"
fi

checks_done
