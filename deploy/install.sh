#!/usr/bin/env bash
# Installs fingerd as a service on a Raspberry Pi (run as root from the repository, after
# `cargo build --release`): the user softfinger in the groups gpio, spi, i2c and softfinger-watch
# (docs/access.md), the udev rules that
# give those groups the devices, the configuration (config/rpi-hand.toml unless one is there
# already), the binaries and the systemd unit. It enables the service but does not start it: check
# the wiring first (README, "Running on a Raspberry Pi").
set -euo pipefail
cd "$(dirname "$0")/.."
[ "$(id -u)" = 0 ] || { echo "install.sh: run as root" >&2; exit 1; }
for bin in target/release/fingerd target/release/fingerctl; do
  [ -x "$bin" ] || { echo "install.sh: no $bin: run cargo build --release first" >&2; exit 1; }
done
for group in gpio spi i2c softfinger softfinger-watch; do getent group "$group" >/dev/null || groupadd --system "$group"; done
id softfinger >/dev/null 2>&1 || useradd --system --gid softfinger --no-create-home --shell /usr/sbin/nologin softfinger
usermod -a -G gpio,spi,i2c,softfinger-watch softfinger
install -m 0644 deploy/99-softfinger.rules /etc/udev/rules.d/99-softfinger.rules
udevadm control --reload && udevadm trigger --subsystem-match=gpio --subsystem-match=spidev --subsystem-match=i2c-dev
install -d -m 0755 /etc/softfinger
[ -e /etc/softfinger/hand.toml ] || install -m 0644 config/rpi-hand.toml /etc/softfinger/hand.toml
# Where the package puts them, and the unit looks for them.
install -m 0755 target/release/fingerd target/release/fingerctl /usr/bin/
/usr/bin/fingerd check-config /etc/softfinger/hand.toml
install -m 0644 deploy/fingerd.service /etc/systemd/system/fingerd.service
# The Zenoh bridge, if it was built (cargo build --release -p softfinger-zenoh): installed, not
# enabled, since it opens a network port (docs/zenoh.md).
if [ -x target/release/softfinger-zenoh ]; then
  install -m 0755 target/release/softfinger-zenoh /usr/local/bin/
  [ -e /etc/softfinger/zenoh.toml ] || install -m 0644 config/zenoh.toml /etc/softfinger/zenoh.toml
  /usr/local/bin/softfinger-zenoh --config /etc/softfinger/zenoh.toml --print-zenoh-config >/dev/null
  install -m 0644 deploy/softfinger-zenoh.service /etc/systemd/system/softfinger-zenoh.service
fi
systemctl daemon-reload
systemctl enable fingerd.service
echo "installed; start with: systemctl start fingerd; watch with: journalctl -u fingerd -f"
