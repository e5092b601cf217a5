#!/usr/bin/env bash
# Tests systemd/install.sh (the fallback for systems without dpkg) with DESTDIR into a
# scratch root, with stub binaries in a scratch target directory, so that it needs
# neither a release build nor root, and changes nothing outside the scratch root:
#
#   systemd/test-install.sh
#
# Checks that every file lands where docs/realtime.md says with its mode, that the
# installed units name only /usr/local paths that exist in the root (the repository's
# units name the Debian package's /usr paths), that the config gets the operators'
# group and is never overwritten by a second run, that a missing binary is a clear
# error, and that --uninstall removes all of it but /etc/ehsd. Any failure fails it.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
root=$scratch/root
target=$scratch/target
mkdir -p "$target/release"
for b in ehsd ehsctl ehs-sim ehs-node; do
    printf '#!/bin/sh\nexit 0\n' >"$target/release/$b"
    chmod +x "$target/release/$b"
done

status=0
passed=0
failed=0
check() { # check DESCRIPTION COMMAND...
    local what=$1
    shift
    if "$@"; then
        echo "ok   $what"
        passed=$((passed + 1))
    else
        echo "FAIL $what"
        failed=$((failed + 1))
        status=1
    fi
}
summary() { echo "test-install: $passed passed, $failed failed"; }
mode_is() { [ -e "$root$2" ] && [ "$(stat -c %a "$root$2")" = "$1" ]; }
install_into_root() { DESTDIR=$root CARGO_TARGET_DIR=$target "$here/install.sh" "$@" >"$scratch/log" 2>&1; }

check "install.sh --bench into DESTDIR" install_into_root --bench
for f in /usr/local/bin/ehsd /usr/local/bin/ehsctl /usr/local/bin/ehs-sim \
    /usr/local/bin/ehs-node /usr/local/lib/ehsd/ehsd-rt-budget; do
    check "$f 0755" mode_is 755 "$f"
done
for f in /etc/systemd/system/ehsd.service /etc/systemd/system/ehs-node.service \
    /usr/lib/sysusers.d/ehsd.conf /usr/lib/tmpfiles.d/ehsd.conf \
    /etc/udev/rules.d/99-ehsd-cpu-latency.rules /etc/systemd/network/vcan0.netdev \
    /etc/systemd/network/vcan0.network /usr/local/share/doc/ehsd/README.md \
    /usr/local/share/doc/ehsd/realtime.md /usr/local/share/doc/ehsd/plotjuggler/ehsd-live.xml \
    /usr/local/share/doc/ehsd/examples/ehsd-stream.conf; do
    check "$f 0644" mode_is 644 "$f"
done
check "/etc/ehsd/ehsd.toml 0640" mode_is 640 /etc/ehsd/ehsd.toml
check "the config's operator_group is ehsd-operator" \
    grep -q '^operator_group = "ehsd-operator"' "$root/etc/ehsd/ehsd.toml"
check "the stream drop-in is not active" test ! -e "$root/etc/systemd/system/ehsd.service.d"

# The installed units: /usr/local paths only, each of which exists in the root.
for unit in ehsd.service ehs-node.service; do
    file=$root/etc/systemd/system/$unit
    check "$unit names no /usr/bin, /usr/lib/ehsd or /usr/share/doc/ehsd path" \
        bash -c "! grep -E '/usr/(bin|lib/ehsd|share/doc/ehsd)/' '$file'"
    paths=$(sed -n -e 's/^Exec[A-Za-z]*=[-+@:!]*\(\/usr\/[^ ]*\).*/\1/p' \
        -e 's/^Documentation=file:\(.*\)$/\1/p' "$file")
    for path in $paths; do
        check "$unit: $path is installed" test -e "$root$path"
    done
    check "$unit differs from the repository's in its paths only" bash -c \
        "diff <(sed 's|/usr/local/|/usr/|g' '$file') '$here/$unit' >/dev/null"
done

echo "# edited" >>"$root/etc/ehsd/ehsd.toml"
check "a second run keeps the existing config" install_into_root
check "... and the config is unchanged" grep -q '^# edited' "$root/etc/ehsd/ehsd.toml"

rm "$target/release/ehs-sim"
if install_into_root; then
    check "a missing binary is refused" false
else
    check "a missing binary is refused with its name" grep -q 'release/ehs-sim not found' "$scratch/log"
fi

check "install.sh --uninstall from DESTDIR" install_into_root --uninstall
left=$(cd "$root" && find . -type f ! -path './etc/ehsd/*' | sort)
check "--uninstall leaves only /etc/ehsd${left:+ (left: $left)}" test -z "$left"
check "--uninstall keeps /etc/ehsd/ehsd.toml" test -f "$root/etc/ehsd/ehsd.toml"
summary
exit "$status"
