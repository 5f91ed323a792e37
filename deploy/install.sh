#!/usr/bin/env bash
# Builds graspdb (with V4L2 cameras) and installs it as a systemd service on a Debian lab
# box. Run from a checkout as root:   sudo deploy/install.sh
# Idempotent: re-running upgrades the binary and keeps the config, data and token.
set -euo pipefail
cd "$(dirname "$0")/.."

[ "$(id -u)" -eq 0 ] || { echo "run as root (sudo $0)" >&2; exit 1; }

echo "== build dependencies (libclang-dev for the v4l feature's bindgen)"
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libclang-dev build-essential pkg-config >/dev/null
command -v cargo >/dev/null || { echo "install the Rust toolchain first (rustup, or Debian's cargo)" >&2; exit 1; }

echo "== build (release, --features v4l)"
# Build as the invoking user when run through sudo, so target/ stays theirs.
if [ -n "${SUDO_USER:-}" ] && [ "$SUDO_USER" != root ]; then
    sudo -u "$SUDO_USER" -H cargo build --release --locked --features v4l
else
    cargo build --release --locked --features v4l
fi

echo "== user, groups, directories"
id graspdb >/dev/null 2>&1 || useradd --system --home-dir /var/lib/graspdb --shell /usr/sbin/nologin graspdb
usermod -a -G dialout,video graspdb
install -d -o graspdb -g graspdb -m 0750 /var/lib/graspdb
install -d -m 0755 /etc/graspdb /usr/local/share/doc/graspdb

echo "== files"
install -m 0755 target/release/graspdb /usr/local/bin/graspdb
if [ ! -e /etc/graspdb/graspdb.toml ]; then
    install -m 0640 -g graspdb deploy/graspdb.example.toml /etc/graspdb/graspdb.toml
    echo "   wrote /etc/graspdb/graspdb.toml from the example: edit the devices for this box"
fi
install -m 0644 README.md /usr/local/share/doc/graspdb/README.md
install -m 0644 deploy/graspdb.service /etc/systemd/system/graspdb.service
install -m 0644 deploy/99-graspdb.rules /etc/udev/rules.d/99-graspdb.rules
udevadm control --reload && udevadm trigger || echo "   (udev not running: rules take effect at next boot)"

echo "== check the config, then start"
sudo -u graspdb /usr/local/bin/graspdb --config /etc/graspdb/graspdb.toml --data-dir /var/lib/graspdb sessions list >/dev/null
systemctl daemon-reload
systemctl enable --now graspdb.service
sleep 2
systemctl --no-pager status graspdb.service | head -n 12 || true
echo
echo "The access token is in /var/lib/graspdb/api-token (unless api.tokens are configured):"
echo "   sudo cat /var/lib/graspdb/api-token"
echo "Dashboard: http://127.0.0.1:8080/  (from elsewhere: ssh -L 8080:127.0.0.1:8080 <this box>)"
