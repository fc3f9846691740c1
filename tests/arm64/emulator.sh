# Sourced by the scripts that run arm64 programs on this machine (tests/arm64/run.sh,
# deploy/test-deb.sh --arm64-root), as root on Debian: installs the cross toolchain and qemu-user
# (Debian packages) and the rustup target, and registers qemu-aarch64 with binfmt_misc, so that
# arm64 executables run here as if they were native (in a chroot too: the registration's F flag).
arm64_target=aarch64-unknown-linux-gnu
if ! command -v aarch64-linux-gnu-gcc >/dev/null || ! command -v qemu-aarch64-static >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc-aarch64-linux-gnu libc6-dev-arm64-cross \
    qemu-user-static binfmt-support >/dev/null
fi
rustup target list --installed | grep -qx "$arm64_target" || rustup target add "$arm64_target"
[ -e /proc/sys/fs/binfmt_misc/register ] || mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc
[ -e /proc/sys/fs/binfmt_misc/qemu-aarch64 ] || update-binfmts --enable qemu-aarch64
