#!/usr/bin/env bash
# Installs ehsd on this machine (or under DESTDIR, for packaging) as docs/realtime.md
# describes, from a release build of this checkout:
#
#   cargo build --release -p ehsd -p ehs-ctl -p ehs-node
#   sudo systemd/install.sh [--bench]          # DESTDIR=/some/root to stage instead
#
# Binaries go to /usr/local/bin, the RT-budget helper to /usr/local/lib/ehsd, the units
# to /etc/systemd/system, the sysusers and udev files to their directories, and
# config/ehsd.toml to /etc/ehsd/ehsd.toml (root:ehsd 0640, with [daemon] operator_group
# set to ehsd-operator) unless a config is already there: an existing config is never
# overwritten. --bench adds the simulated joint node's unit and the vcan0
# netdev/network files. Nothing is enabled or started; when installing into the live
# root (no DESTDIR) it creates the ehsd user and the ehsd-operator group and reloads
# systemd and udev.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(dirname "$here")
dest=${DESTDIR:-}
bench=no
for arg in "$@"; do
    case "$arg" in
    --bench) bench=yes ;;
    -h | --help)
        sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'
        exit 0
        ;;
    *)
        echo "install.sh: unknown argument '$arg' (see --help)" >&2
        exit 2
        ;;
    esac
done

release=${CARGO_TARGET_DIR:-$repo/target}/release
bins=(ehsd ehsctl)
[ "$bench" = yes ] && bins+=(ehs-node)
for b in "${bins[@]}"; do
    if [ ! -x "$release/$b" ]; then
        echo "install.sh: $release/$b not found: run cargo build --release -p ehsd -p ehs-ctl -p ehs-node first" >&2
        exit 1
    fi
done

install -d "$dest/usr/local/bin" "$dest/usr/local/lib/ehsd" "$dest/etc/systemd/system" \
    "$dest/usr/lib/sysusers.d" "$dest/etc/udev/rules.d" "$dest/etc/ehsd"
for b in "${bins[@]}"; do
    install -m 0755 "$release/$b" "$dest/usr/local/bin/$b"
done
install -m 0755 "$here/ehsd-rt-budget" "$dest/usr/local/lib/ehsd/ehsd-rt-budget"
install -m 0644 "$here/ehsd.service" "$dest/etc/systemd/system/ehsd.service"
install -m 0644 "$here/ehsd.sysusers" "$dest/usr/lib/sysusers.d/ehsd.conf"
install -m 0644 "$here/99-ehsd-cpu-latency.rules" "$dest/etc/udev/rules.d/99-ehsd-cpu-latency.rules"
if [ "$bench" = yes ]; then
    install -d "$dest/etc/systemd/network"
    install -m 0644 "$here/ehs-node.service" "$dest/etc/systemd/system/ehs-node.service"
    install -m 0644 "$here/vcan0.netdev" "$here/vcan0.network" "$dest/etc/systemd/network/"
fi

if [ -z "$dest" ] && command -v systemd-sysusers >/dev/null; then
    systemd-sysusers /usr/lib/sysusers.d/ehsd.conf
fi
config="$dest/etc/ehsd/ehsd.toml"
if [ -e "$config" ]; then
    echo "install.sh: keeping the existing $config"
else
    install -m 0640 "$repo/config/ehsd.toml" "$config"
    # The operators: the group ehsd.sysusers creates (the shipped file has none).
    sed -i 's/^operator_group = ""/operator_group = "ehsd-operator"/' "$config"
    grep -q '^operator_group = "ehsd-operator"' "$config" || {
        echo "install.sh: cannot set [daemon] operator_group in $config" >&2
        exit 1
    }
    if getent group ehsd >/dev/null; then
        chgrp ehsd "$config"
    fi
fi
if [ -z "$dest" ]; then
    if [ -d /run/systemd/system ]; then
        systemctl daemon-reload
    fi
    if command -v udevadm >/dev/null; then
        udevadm control --reload || true
    fi
fi
echo "install.sh: installed ${bins[*]} and the units under ${dest:-/}"
echo "install.sh: operators: usermod -aG ehsd,ehsd-operator NAME (ehsd alone: status, telemetry, estop)"
echo "install.sh: edit /etc/ehsd/ehsd.toml, then: systemctl enable --now ehsd"
