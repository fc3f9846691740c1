#!/usr/bin/env bash
# The hardware backend's tests against real kernel devices. Boots Debian's kernel under QEMU (TCG)
# with gpio-sim (built here, out of tree, from Debian's kernel source), i2c-stub and spi-adc-sim
# (ours: an SPI controller with an emulated MCP3208, bound to spidev), and runs the `kernel` test
# binary of softfinger-tests (tests/kernel/tests) and fingerd inside the guest.
#
#   tests/kernel/run.sh                 install what is missing, build, boot, run every test
#   tests/kernel/run.sh --figures       the same, then the I/O benchmark (README, "Hardware I/O")
#   tests/kernel/run.sh --arch arm64    the same on Debian's arm64 kernel (the Pi's architecture):
#                                       qemu-system-aarch64's virt machine, the modules and the
#                                       programs cross-built for aarch64 (README "Release")
#
# amd64 uses Debian's i2c-stub; Debian's arm64 kernel does not build it, so it is built here from the
# kernel source like gpio-sim. arm64 adds the arm64 architecture to dpkg to fetch the kernel, its
# headers and busybox; the modules are built with the host's kbuild tools and the cross compiler.
#
# Contract: the last line printed is "N passed, M failed"; the exit status is 0 only when every
# test passed. Work files (the kernel, the modules, the initramfs, the console log) go to
# target/kernel/<kernel version>/ (SOFTFINGER_KERNEL_WORK overrides target/kernel).
# SOFTFINGER_KERNEL_FILTER=NAME runs only the tests whose names contain NAME.
set -uo pipefail

HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
FIGURES=0
ARCH=amd64
usage() { echo "usage: tests/kernel/run.sh [--figures] [--arch amd64|arm64]" >&2; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --figures) FIGURES=1 ;;
    --arch) ARCH=${2:-}; shift ;;
    *) usage ;;
  esac
  shift
done
case "$ARCH" in amd64 | arm64) ;; *) usage ;; esac

fail() {
  echo "run.sh: $*" >&2
  echo "0 passed, 1 failed"
  exit 1
}
step() { echo "== $* ($(date +%T))"; }

# --- What the guest needs, from Debian's archive ---------------------------------------------
step "packages"
apt_install() {
  local missing=()
  for p in "$@"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "installing ${missing[*]}"
  if [ -z "${APT_UPDATED:-}" ]; then apt-get update -qq || return 1; APT_UPDATED=1; fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}
command -v apt-get >/dev/null || fail "needs a Debian system (apt-get) to install QEMU and fetch a kernel"
apt_install cpio xz-utils make gcc bc || fail "could not install the build tools"
if [ "$ARCH" = arm64 ]; then
  apt_install qemu-system-arm gcc-aarch64-linux-gnu libc6-dev-arm64-cross || fail "could not install QEMU and the cross compiler"
  if ! dpkg --print-foreign-architectures | grep -qx arm64; then
    dpkg --add-architecture arm64 && apt-get update -qq && APT_UPDATED=1 || fail "could not add the arm64 architecture to dpkg"
  fi
else
  apt_install qemu-system-x86 busybox-static || fail "could not install QEMU and busybox"
fi
# The kernel the meta-package points at now (security updates move it): build against exactly it.
KVER=$(apt-cache depends "linux-image-$ARCH:$ARCH" 2>/dev/null | grep -o 'linux-image-[0-9][^ :]*' | head -1 | sed 's/^linux-image-//')
[ -n "$KVER" ] || fail "cannot tell which kernel linux-image-$ARCH points at"
SERIES=$(echo "$KVER" | grep -o '^[0-9]*\.[0-9]*')

WORK=${SOFTFINGER_KERNEL_WORK:-$ROOT/target/kernel}/$KVER
mkdir -p "$WORK"
# The image and the source are only unpacked here, not installed: no initramfs is generated and
# the host's /boot is left alone.
fetch() { # package[:arch], what to take out of it
  local deb name=${1%:*}
  [ -e "$WORK/pkg/$name.done" ] && return 0
  mkdir -p "$WORK/pkg" && rm -f "$WORK"/pkg/"$name"_*.deb
  (cd "$WORK/pkg" && apt-get download -q "$1" >/dev/null 2>&1) || return 1
  deb=$(ls "$WORK"/pkg/"$name"_*.deb) && dpkg-deb --fsys-tarfile "$deb" | tar -x -C "$WORK/pkg" "$2" && rm -f "$deb" \
    && touch "$WORK/pkg/$name.done"
}
fetch "linux-image-$KVER:$ARCH" ./ || fail "could not fetch linux-image-$KVER"
fetch "linux-source-$SERIES" "./usr/src/linux-source-$SERIES.tar.xz" || fail "could not fetch linux-source-$SERIES"
MODULES=$WORK/pkg/lib/modules/$KVER
if [ "$ARCH" = arm64 ]; then
  # The arm64 headers, unpacked, with the host's kbuild tools (fixdep, modpost: programs for this
  # machine) and the architecture-independent common headers, installed.
  apt_install "linux-headers-${KVER%-arm64}-common" "linux-kbuild-$SERIES" || fail "could not install the kbuild tools of $SERIES"
  fetch "linux-headers-$KVER:arm64" ./ || fail "could not fetch linux-headers-$KVER"
  mkdir -p "$WORK/pkg/usr/lib" && ln -sfn "/usr/lib/linux-kbuild-$SERIES" "$WORK/pkg/usr/lib/linux-kbuild-$SERIES"
  fetch busybox-static:arm64 ./bin/busybox || fail "could not fetch busybox-static for arm64"
  HEADERS=$WORK/pkg/usr/src/linux-headers-$KVER
  BUSYBOX=$WORK/pkg/bin/busybox
  MAKE_ARCH=(ARCH=arm64 CROSS_COMPILE=aarch64-linux-gnu-)
else
  apt_install "linux-headers-$KVER" || fail "could not install the headers of $KVER"
  HEADERS=/usr/src/linux-headers-$KVER
  BUSYBOX=/bin/busybox
  MAKE_ARCH=()
fi
[ -f "$HEADERS/Makefile" ] || fail "no kernel headers in $HEADERS"

# --- The kernel, uncompressed (decompressing under TCG costs 8-12 s per boot) -----------------
step "kernel $KVER"
# Debian's arm64 image is an uncompressed Image already.
KERNEL=$WORK/pkg/boot/vmlinuz-$KVER
[ "$ARCH" = amd64 ] && KERNEL=$WORK/vmlinux
if [ "$ARCH" = amd64 ] && [ ! -s "$WORK/vmlinux" ]; then
  image=$WORK/pkg/boot/vmlinuz-$KVER
  offset=$(LC_ALL=C grep -obUaP '\xFD7zXZ\x00' "$image" | head -1 | cut -d: -f1)
  [ -n "$offset" ] || fail "no xz stream in $image"
  tail -c +$((offset + 1)) "$image" | xz -dc >"$WORK/vmlinux.part" 2>/dev/null
  head -c 4 "$WORK/vmlinux.part" | grep -q ELF || fail "no ELF kernel in $image"
  mv "$WORK/vmlinux.part" "$WORK/vmlinux"
fi

# --- The modules ------------------------------------------------------------------------------
step "modules"
build_module() { # dir name
  make -s -C "$HEADERS" "${MAKE_ARCH[@]}" M="$1" modules 2>&1 | grep -v 'Skipping BTF' || true
  [ -f "$1/$2.ko" ] || fail "building $2 failed"
}
# gpio-sim: Debian does not build it. Its source, and irq_sim.c that it needs, with the one change
# that lets it build as a module: irq_to_desc() is not exported.
GSIM=$WORK/gpio-sim
if [ ! -f "$GSIM/gpio-sim.ko" ]; then
  rm -rf "$GSIM" && mkdir -p "$GSIM"
  src=linux-source-$SERIES
  tar -xJf "$WORK/pkg/usr/src/$src.tar.xz" -C "$GSIM" "$src/drivers/gpio/gpio-sim.c" "$src/drivers/gpio/gpiolib.h" \
    "$src/kernel/irq/irq_sim.c" || fail "extracting gpio-sim from $src.tar.xz"
  mv "$GSIM/$src/drivers/gpio/gpio-sim.c" "$GSIM/gpio-sim-core.c"
  mv "$GSIM/$src/drivers/gpio/gpiolib.h" "$GSIM/"
  sed 's/handle_simple_irq(irq_to_desc(irqnum))/generic_handle_irq(irqnum)/' \
    "$GSIM/$src/kernel/irq/irq_sim.c" >"$GSIM/irq_sim.c"
  grep -q 'generic_handle_irq(irqnum)' "$GSIM/irq_sim.c" || fail "irq_sim.c of $SERIES changed: patch it anew"
  rm -rf "${GSIM:?}/$src"
  printf 'obj-m := gpio-sim.o\ngpio-sim-y := gpio-sim-core.o irq_sim.o\n' >"$GSIM/Kbuild"
  build_module "$GSIM" gpio-sim
fi
# i2c-stub, where Debian does not build it (arm64).
I2CSTUB=$MODULES/kernel/drivers/i2c/i2c-stub.ko
if [ ! -f "$I2CSTUB" ] && [ ! -f "$I2CSTUB.xz" ]; then
  I2CSTUB=$WORK/i2c-stub/i2c-stub.ko
  if [ ! -f "$I2CSTUB" ]; then
    rm -rf "$WORK/i2c-stub" && mkdir -p "$WORK/i2c-stub"
    tar -xJf "$WORK/pkg/usr/src/linux-source-$SERIES.tar.xz" -C "$WORK/i2c-stub" --strip-components=3 \
      "linux-source-$SERIES/drivers/i2c/i2c-stub.c" || fail "extracting i2c-stub from linux-source-$SERIES"
    echo 'obj-m := i2c-stub.o' >"$WORK/i2c-stub/Kbuild"
    build_module "$WORK/i2c-stub" i2c-stub
  fi
fi
SSIM=$WORK/spi-adc-sim
if [ ! -f "$SSIM/spi-adc-sim.ko" ] || ! cmp -s "$HERE/spi-adc-sim/spi-adc-sim.c" "$SSIM/spi-adc-sim.c"; then
  rm -rf "$SSIM" && mkdir -p "$SSIM" && cp "$HERE/spi-adc-sim/spi-adc-sim.c" "$HERE/spi-adc-sim/Kbuild" "$SSIM/"
  build_module "$SSIM" spi-adc-sim
fi

# --- The programs (the test profile, as `cargo test` builds them) -----------------------------
# fingerd, the kernel tests and their helper programs (the plant of the closed loop, a holder of
# lines to kill, the I/O figures), each built in the selection its architecture's other lanes use,
# so that nothing is built twice: on x86-64 that of tests/run.sh, on arm64 tests/arm64/build.sh's.
step "cargo build"
cd "$ROOT" || fail "no $ROOT"
HELPERS=(kernel-plant kernel-lines-held kernel-io-figures)
if [ "$ARCH" = arm64 ]; then
  rustup target list --installed | grep -qx aarch64-unknown-linux-gnu || rustup target add aarch64-unknown-linux-gnu \
    || fail "could not add the rustup target aarch64-unknown-linux-gnu"
  tests/arm64/build.sh || fail "building the arm64 binaries"
  FINGERD=$ROOT/target/aarch64-unknown-linux-gnu/debug/fingerd
  TESTS=$(awk '$1 == "kernel" { print $2 }' target/aarch64-unknown-linux-gnu/test-binaries.txt)
else
  FINGERD=$ROOT/target/debug/fingerd
  TESTS=$(tests/cargo-test.sh --no-run --features softfinger-tests/kernel-devices --message-format=json \
    | grep -o '"executable":"[^"]*/kernel-[0-9a-f]*"' | tail -1 | cut -d'"' -f4)
fi
[ -x "$TESTS" ] || fail "building the kernel tests"
[ -x "$FINGERD" ] || fail "building fingerd"

# --- The initramfs ----------------------------------------------------------------------------
step "initramfs"
RAMFS=$WORK/root
rm -rf "$RAMFS" && mkdir -p "$RAMFS"/{bin,dev,proc,sys,tmp,etc,lib/modules}
cp "$BUSYBOX" "$RAMFS/bin/busybox"
cp "$FINGERD" "$RAMFS/bin/fingerd"
cp "$TESTS" "$RAMFS/bin/kernel-tests"
for helper in "${HELPERS[@]}"; do cp "$(dirname "$FINGERD")/$helper" "$RAMFS/bin/"; done
# The programs' shared libraries and loader, at the paths they are linked against.
if [ "$ARCH" = arm64 ]; then
  # From the cross libc, into /lib (the loader's default path and the interpreter's directory).
  for lib in ld-linux-aarch64.so.1 $(aarch64-linux-gnu-readelf -d "$FINGERD" "$TESTS" "${HELPERS[@]/#/$RAMFS/bin/}" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p' | sort -u); do
    cp -L "/usr/aarch64-linux-gnu/lib/$lib" "$RAMFS/lib/" || fail "no arm64 $lib in /usr/aarch64-linux-gnu/lib"
  done
else
  for lib in $( (ldd "$FINGERD"; ldd "$TESTS"; for h in "${HELPERS[@]}"; do ldd "$RAMFS/bin/$h"; done) | grep -o '/[^ ]*' | sort -u); do
    mkdir -p "$RAMFS$(dirname "$lib")" && cp -L "$lib" "$RAMFS$lib"
  done
fi
for m in "$MODULES/kernel/fs/configfs/configfs.ko" "$MODULES/kernel/drivers/i2c/i2c-dev.ko" \
  "$I2CSTUB" "$GSIM/gpio-sim.ko" "$SSIM/spi-adc-sim.ko"; do
  if [ -f "$m" ]; then cp "$m" "$RAMFS/lib/modules/"
  elif [ -f "$m.xz" ]; then xz -dc "$m.xz" >"$RAMFS/lib/modules/$(basename "$m")"
  else fail "no module $m"; fi
done
TEST_ARGS="--test-threads=1 --nocapture ${SOFTFINGER_KERNEL_FILTER:-}"
FIGURES_RUN=
[ "$FIGURES" = 1 ] && FIGURES_RUN="/bin/kernel-io-figures >> /tmp/tests.log 2>&1 || status=1"
cat >"$RAMFS/init" <<EOF
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mkdir -p /dev/shm
mount -t tmpfs tmpfs /dev/shm
mount -t tmpfs tmpfs /tmp
for m in configfs gpio-sim i2c-dev spi-adc-sim; do insmod /lib/modules/\$m.ko || echo "guest: insmod \$m failed"; done
insmod /lib/modules/i2c-stub.ko chip_addr=0x48 || echo "guest: insmod i2c-stub failed"
mount -t configfs none /sys/kernel/config
G=/sys/kernel/config/gpio-sim/hand
mkdir \$G \$G/bank0
echo 16 > \$G/bank0/num_lines
for n in 0 1 2 3 4 5 6 7 8 9; do mkdir \$G/bank0/line\$n; echo valve\$n > \$G/bank0/line\$n/name; done
echo 1 > \$G/live
cd /tmp
SOFTFINGER_FINGERD=/bin/fingerd /bin/kernel-tests $TEST_ARGS > /tmp/tests.log 2>&1
status=\$?
$FIGURES_RUN
echo "=== guest: Linux \$(uname -r) on \$(uname -m)"
echo "=== kernel tests begin"
cat /tmp/tests.log
echo "=== kernel tests status \$status"
poweroff -f
EOF
chmod +x "$RAMFS/init"
(cd "$RAMFS" && find . | cpio -o -H newc --quiet) >"$WORK/initramfs.cpio" || fail "packing the initramfs"

# --- Boot -------------------------------------------------------------------------------------
step "boot"
LOG=$WORK/console.log
if [ "$ARCH" = arm64 ]; then
  # The virt machine's own GPIO controller (a PL061, built into Debian's kernel) would take
  # gpiochip0; it is kept from probing so that gpio-sim's chip is gpiochip0 on both architectures.
  QEMU=(qemu-system-aarch64 -M virt -cpu cortex-a72)
  APPEND="console=ttyAMA0 initcall_blacklist=pl061_gpio_driver_init"
else
  QEMU=(qemu-system-x86_64 -cpu max)
  APPEND="console=ttyS0 tsc=reliable"
fi
timeout 900 "${QEMU[@]}" -accel tcg -m 1G -smp 2 -nodefaults -nographic -serial stdio \
  -no-reboot -kernel "$KERNEL" -initrd "$WORK/initramfs.cpio" \
  -append "$APPEND quiet panic=-1 mitigations=off nokaslr" </dev/null >"$LOG" 2>&1
qemu_status=$?
tr -d '\r' <"$LOG" | sed -n 's/^=== guest: //p'
tr -d '\r' <"$LOG" | sed -n '/^=== kernel tests begin/,/^=== kernel tests status/p' | sed '1d;$d'
guest_status=$(tr -d '\r' <"$LOG" | sed -n 's/^=== kernel tests status \([0-9]*\).*/\1/p' | tail -1)
summary=$(tr -d '\r' <"$LOG" | grep '^test result:' | tail -1)
passed=$(echo "$summary" | sed -n 's/.* \([0-9]*\) passed.*/\1/p')
failed=$(echo "$summary" | sed -n 's/.* \([0-9]*\) failed.*/\1/p')
if [ -z "$guest_status" ] || [ -z "$passed" ]; then
  echo "run.sh: the guest did not finish its tests (qemu exit $qemu_status); the console log: $LOG" >&2
  tail -20 "$LOG" | tr -d '\r' >&2
  echo "${passed:-0} passed, $(( ${failed:-0} + 1 )) failed"
  exit 1
fi
echo "$passed passed, $failed failed"
[ "$guest_status" = 0 ] && [ "$failed" = 0 ]
