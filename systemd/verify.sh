#!/usr/bin/env bash
# Verifies the unit files in this directory with `systemd-analyze verify`, in a
# throw-away root so that it needs neither the installed binaries nor root's units:
#
#   systemd/verify.sh
#
# The root gets the host's packaged units (so that targets such as sysinit.target
# resolve) and a stub executable at every absolute path an Exec*= line names (verify
# checks that each command exists and is executable). Any message from verify, a
# warning included, fails the check; a deliberately broken copy of a unit must fail
# too, which proves the check is live. The helper script and the Debian maintainer
# scripts are syntax-checked with sh -n, the other scripts with bash -n,
# the udev rules with `udevadm verify` where the host has it (systemd 254+), and the
# .netdev/.network files get a section-name check only (systemd-analyze does not verify
# systemd-networkd files).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
command -v systemd-analyze >/dev/null || {
    echo "verify.sh: systemd-analyze not found (Debian: apt-get install systemd)" >&2
    exit 1
}
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT

host_units=/usr/lib/systemd/system
[ -d "$host_units" ] || host_units=/lib/systemd/system
mkdir -p "$root/usr/lib/systemd/system" "$root/etc/systemd/system"
cp -a "$host_units/." "$root/usr/lib/systemd/system/"

units=()
for unit in "$here"/*.service; do
    name=$(basename "$unit")
    units+=("$name")
    cp "$unit" "$root/etc/systemd/system/$name"
    # Exec*=[prefixes]/absolute/path args...
    sed -n 's/^Exec[A-Za-z]*=[-+@:!]*\(\/[^ ]*\).*/\1/p' "$unit" | while read -r exe; do
        mkdir -p "$root$(dirname "$exe")"
        [ -e "$root$exe" ] || printf '#!/bin/sh\nexit 0\n' >"$root$exe"
        chmod +x "$root$exe"
    done
done

analyze() {
    systemd-analyze verify --root="$root" --recursive-errors=no --man=no "$@" 2>&1
}

status=0
for name in "${units[@]}"; do
    out=$(analyze "$name") || true
    if [ -n "$out" ]; then
        echo "FAIL $name:"
        echo "$out" | sed 's/^/    /'
        status=1
    else
        echo "ok   $name"
    fi
done

# The check must bite: an unknown key in a copy of the first unit must be reported.
broken=verify-selfcheck.service
sed 's/^Type=/Typo=/' "$root/etc/systemd/system/${units[0]}" >"$root/etc/systemd/system/$broken"
if [ -z "$(analyze "$broken" || true)" ]; then
    echo "FAIL verify.sh self-check: a unit with an unknown key passed systemd-analyze"
    status=1
else
    echo "ok   self-check (a broken unit is rejected)"
fi

if sh -n "$here/ehsd-rt-budget"; then
    echo "ok   ehsd-rt-budget (sh -n)"
else
    status=1
fi
for script in install.sh test-install.sh test-deb.sh; do
    if bash -n "$here/$script"; then
        echo "ok   $script (bash -n)"
    else
        status=1
    fi
done
# The Debian package's maintainer scripts: cargo-deb puts its fragments at #DEBHELPER#.
for script in "$here"/debian/postinst "$here"/debian/postrm; do
    if sh -n "$script" && grep -q '^#DEBHELPER#$' "$script"; then
        echo "ok   debian/$(basename "$script") (sh -n, #DEBHELPER#)"
    else
        echo "FAIL debian/$(basename "$script"): a syntax error or no #DEBHELPER# line"
        status=1
    fi
done

# `udevadm verify` exists from systemd 254 on; older hosts skip the rules check.
if udevadm verify --help >/dev/null 2>&1; then
    if udevadm verify "$here"/*.rules; then
        echo "ok   udev rules (udevadm verify)"
    else
        status=1
    fi
else
    echo "skip udev rules (no udevadm verify on this host)"
fi

for file in "$here"/*.netdev "$here"/*.network; do
    bad=$(sed -n 's/^\[\(.*\)\]$/\1/p' "$file" | grep -vxE 'Match|Link|NetDev|Network|CAN' || true)
    if [ -n "$bad" ]; then
        echo "FAIL $(basename "$file"): unknown section(s) $bad"
        status=1
    else
        echo "ok   $(basename "$file") (sections only)"
    fi
done
exit "$status"
