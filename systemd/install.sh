#!/usr/bin/env bash
# Installs ehsd under /usr/local from a release build of this checkout: the fallback for
# systems without dpkg (on Debian/Ubuntu install the package of `cargo xtask deb`
# instead; docs/realtime.md):
#
#   cargo build --release -p ehsd -p ehs-socket -p ehs-sim -p ehs-node
#   sudo systemd/install.sh [--bench]          # DESTDIR=/some/root to stage instead
#   sudo systemd/install.sh --uninstall        # removes it again (keeps /etc/ehsd)
#
# Binaries (ehs-node with --bench only) go to /usr/local/bin, the RT-budget helper to /usr/local/lib/ehsd, the docs
# to /usr/local/share/doc/ehsd, the units to /etc/systemd/system (their /usr/bin,
# /usr/lib/ehsd and /usr/share/doc/ehsd paths rewritten to /usr/local), the sysusers and
# tmpfiles entries and the udev rule to their directories, and config/ehsd.toml to
# /etc/ehsd/ehsd.toml (root:ehsd 0640, with [daemon] operator_group set to
# ehsd-operator) unless a config is already there: an existing config is never
# overwritten. --bench adds the simulated joint node's unit and the vcan0
# netdev/network files. Nothing is enabled or started; when installing into the live
# root (no DESTDIR) it creates the ehsd user, the ehsd-operator group and the data
# directories and reloads systemd and udev.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(dirname "$here")
dest=${DESTDIR:-}
bench=no
uninstall=no
for arg in "$@"; do
    case "$arg" in
    --bench) bench=yes ;;
    --uninstall) uninstall=yes ;;
    -h | --help)
        sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'
        exit 0
        ;;
    *)
        echo "install.sh: unknown argument '$arg' (see --help)" >&2
        exit 2
        ;;
    esac
done

bins=(ehsd ehsctl ehs-sim)
[ "$bench" = yes ] && bins+=(ehs-node)
doc=/usr/local/share/doc/ehsd
# Every path this script installs (directories end in /), for --uninstall; the config in
# /etc/ehsd, the users and their data are never removed.
installed=(/usr/local/bin/ehsd /usr/local/bin/ehsctl /usr/local/bin/ehs-sim
    /usr/local/bin/ehs-node /usr/local/lib/ehsd/ "$doc/"
    /etc/systemd/system/ehsd.service /etc/systemd/system/ehs-node.service
    /etc/systemd/network/vcan0.netdev /etc/systemd/network/vcan0.network
    /usr/lib/sysusers.d/ehsd.conf /usr/lib/tmpfiles.d/ehsd.conf
    /etc/udev/rules.d/99-ehsd-cpu-latency.rules)

reload() {
    if [ -z "$dest" ] && [ -d /run/systemd/system ]; then
        systemctl daemon-reload
    fi
    if [ -z "$dest" ] && command -v udevadm >/dev/null; then
        udevadm control --reload || true
    fi
}

if [ "$uninstall" = yes ]; then
    if [ -z "$dest" ] && [ -d /run/systemd/system ] && systemctl --quiet is-active ehsd ehs-node; then
        echo "install.sh: ehsd or ehs-node is running: stop it first (systemctl stop ehsd ehs-node)" >&2
        exit 1
    fi
    for path in "${installed[@]}"; do
        # Never a file of the Debian package (the sysusers and tmpfiles entries share paths).
        if [ -z "$dest" ] && command -v dpkg-query >/dev/null && dpkg-query -S "${path%/}" >/dev/null 2>&1; then
            echo "install.sh: kept $path: it belongs to a Debian package"
        elif [ -e "$dest$path" ]; then
            rm -r "$dest$path"
            echo "install.sh: removed $dest$path"
        fi
    done
    reload
    echo "install.sh: kept ${dest}/etc/ehsd, the users ehsd and ehsd-operator, /var/lib/ehsd and /var/log/ehsd"
    exit 0
fi

release=${CARGO_TARGET_DIR:-$repo/target}/release
for b in "${bins[@]}"; do
    if [ ! -x "$release/$b" ]; then
        echo "install.sh: $release/$b not found: run cargo build --release -p ehsd -p ehs-socket -p ehs-sim -p ehs-node first" >&2
        exit 1
    fi
done

install -d "$dest/usr/local/bin" "$dest/usr/local/lib/ehsd" "$dest/etc/systemd/system" \
    "$dest/usr/lib/sysusers.d" "$dest/usr/lib/tmpfiles.d" "$dest/etc/udev/rules.d" \
    "$dest/etc/ehsd" "$dest$doc/examples" "$dest$doc/figures" "$dest$doc/plotjuggler"
for b in "${bins[@]}"; do
    install -m 0755 "$release/$b" "$dest/usr/local/bin/$b"
done
install -m 0755 "$here/ehsd-rt-budget" "$dest/usr/local/lib/ehsd/ehsd-rt-budget"
install -m 0644 "$repo/README.md" "$repo"/docs/*.md "$dest$doc/"
install -m 0644 "$repo"/docs/figures/*.png "$dest$doc/figures/"
install -m 0644 "$repo"/docs/plotjuggler/*.xml "$dest$doc/plotjuggler/"
install -m 0644 "$here/ehsd-stream.conf" "$here/vcan0.netdev" "$here/vcan0.network" "$dest$doc/examples/"

# The units name the Debian package's paths; this installs under /usr/local.
install_unit() {
    local target=$dest/etc/systemd/system/$1
    sed -e 's|/usr/bin/|/usr/local/bin/|g' -e 's|/usr/lib/ehsd/|/usr/local/lib/ehsd/|g' \
        -e 's|/usr/share/doc/ehsd/|/usr/local/share/doc/ehsd/|g' "$here/$1" >"$target"
    chmod 0644 "$target"
    if grep -qE '/usr/(bin|lib/ehsd|share/doc/ehsd)/' "$target"; then
        echo "install.sh: $target still names a path outside /usr/local" >&2
        exit 1
    fi
}
install_unit ehsd.service
install -m 0644 "$here/ehsd.sysusers" "$dest/usr/lib/sysusers.d/ehsd.conf"
install -m 0644 "$here/ehsd.tmpfile" "$dest/usr/lib/tmpfiles.d/ehsd.conf"
install -m 0644 "$here/99-ehsd-cpu-latency.rules" "$dest/etc/udev/rules.d/99-ehsd-cpu-latency.rules"
if [ "$bench" = yes ]; then
    install -d "$dest/etc/systemd/network"
    install_unit ehs-node.service
    install -m 0644 "$here/vcan0.netdev" "$here/vcan0.network" "$dest/etc/systemd/network/"
fi

if [ -z "$dest" ] && command -v systemd-sysusers >/dev/null; then
    systemd-sysusers /usr/lib/sysusers.d/ehsd.conf
    if command -v systemd-tmpfiles >/dev/null; then
        systemd-tmpfiles --create /usr/lib/tmpfiles.d/ehsd.conf
    fi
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
reload
echo "install.sh: installed ${bins[*]} and the units under ${dest:-/}"
echo "install.sh: operators: usermod -aG ehsd,ehsd-operator NAME (ehsd alone: status, telemetry, estop)"
echo "install.sh: edit /etc/ehsd/ehsd.toml, then: systemctl enable --now ehsd"
