#!/usr/bin/env bash
# Checks the Debian package that `cargo xtask deb` built (docs/realtime.md):
#
#   systemd/test-deb.sh target/debian/ehsd_*.deb              # inspects it only
#   sudo systemd/test-deb.sh --install target/debian/ehsd_*.deb
#
# Inspection (dpkg-deb, no root): every file the package must hold, with its owner and
# mode (the config 0640, a conffile, with the operators' group set and otherwise
# config/ehsd.toml; the units as in systemd/, and every path they name inside the
# package); nothing active under /etc/systemd or a unit drop-in directory; maintainer
# scripts that never enable or start a unit; then lintian where it is installed (its
# errors fail the check, its warnings are printed).
#
# --install changes this machine (root; for a throw-away one such as CI's): it refuses
# while files of systemd/install.sh are in the way, installs the package with apt-get,
# runs `systemd-analyze verify` on the installed units, checks the users, the config's
# owner and mode, the data directories and that nothing is enabled, then purges the
# package and checks that none of its files, /etc/ehsd included, is left.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(dirname "$here")
install=no
if [ "${1:-}" = --install ]; then
    install=yes
    shift
fi
if [ "$#" -ne 1 ] || [ ! -f "$1" ]; then
    echo "usage: systemd/test-deb.sh [--install] target/debian/ehsd_VERSION_ARCH.deb (cargo xtask deb builds it)" >&2
    exit 2
fi
deb=$(realpath "$1")
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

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
summary() { echo "test-deb: $passed passed, $failed failed"; }

# "MODE OWNER PATH" of every entry.
dpkg-deb -c "$deb" | awk '{ print $1, $2, $6 }' >"$scratch/contents"
dpkg-deb -e "$deb" "$scratch/control"
mkdir "$scratch/data"
dpkg-deb -x "$deb" "$scratch/data"
has() { grep -qxE -- "$1 (root/root|0/0) \./${2#/}" "$scratch/contents"; }

for f in /usr/bin/ehsd /usr/bin/ehsctl /usr/bin/ehs-sim /usr/bin/ehs-node \
    /usr/lib/ehsd/ehsd-rt-budget; do
    check "$f -rwxr-xr-x root/root" has -rwxr-xr-x "$f"
done
docs=(/usr/share/doc/ehsd/README.md /usr/share/doc/ehsd/copyright
    /usr/share/doc/ehsd/changelog.Debian.gz)
for f in "$repo"/docs/*.md "$repo"/docs/figures/*.png "$repo"/docs/plotjuggler/*.xml; do
    docs+=("/usr/share/doc/ehsd/${f#"$repo"/docs/}")
done
for f in /usr/lib/systemd/system/ehsd.service /usr/lib/systemd/system/ehs-node.service \
    /usr/lib/sysusers.d/ehsd.conf /usr/lib/tmpfiles.d/ehsd.conf \
    /usr/lib/udev/rules.d/99-ehsd-cpu-latency.rules "${docs[@]}" \
    /usr/share/doc/ehsd/examples/ehsd-stream.conf /usr/share/doc/ehsd/examples/vcan0.netdev \
    /usr/share/doc/ehsd/examples/vcan0.network; do
    check "$f -rw-r--r-- root/root" has -rw-r--r-- "$f"
done
check "/etc/ehsd/ehsd.toml -rw-r----- root/root (postinst sets the group)" \
    has -rw-r----- /etc/ehsd/ehsd.toml
check "conffiles: /etc/ehsd/ehsd.toml only" \
    test "$(cat "$scratch/control/conffiles" 2>/dev/null)" = /etc/ehsd/ehsd.toml
check "the packaged config sets operator_group = \"ehsd-operator\"" \
    grep -q '^operator_group = "ehsd-operator"' "$scratch/data/etc/ehsd/ehsd.toml"
check "... and is config/ehsd.toml otherwise" bash -c "diff \
    <(sed 's/^operator_group = \"ehsd-operator\"/operator_group = \"\"/' '$scratch/data/etc/ehsd/ehsd.toml') \
    '$repo/config/ehsd.toml' >/dev/null"
check "nothing under /etc but /etc/ehsd (no drop-in, no vcan0 for networkd)" \
    bash -c "! awk '{ print \$3 }' '$scratch/contents' | grep -E '^\./etc/.' | grep -vE '^\./etc/ehsd/(ehsd\.toml)?$'"
check "no unit drop-in directory" bash -c "! grep -q 'systemd/system/.*\.d/' '$scratch/contents'"
check "sysusers and tmpfiles entries are the repository's" bash -c \
    "cmp -s '$scratch/data/usr/lib/sysusers.d/ehsd.conf' '$here/ehsd.sysusers' &&
     cmp -s '$scratch/data/usr/lib/tmpfiles.d/ehsd.conf' '$here/ehsd.tmpfile'"
for unit in ehsd.service ehs-node.service; do
    file=$scratch/data/usr/lib/systemd/system/$unit
    check "$unit is systemd/$unit" cmp -s "$file" "$here/$unit"
    paths=$(sed -n -e 's/^Exec[A-Za-z]*=[-+@:!]*\(\/usr\/[^ ]*\).*/\1/p' \
        -e 's/^Documentation=file:\(.*\)$/\1/p' "$file")
    for path in $paths; do
        check "$unit: $path is in the package" test -f "$scratch/data$path"
    done
done
postinst=$scratch/control/postinst
check "postinst: the units stay disabled (debian-installed, not enable)" bash -c \
    "[ \$(grep -c 'deb-systemd-helper debian-installed' '$postinst') = 2 ] &&
     ! grep -q 'was-enabled defaults to true' '$postinst'"
check "no maintainer script starts or restarts a unit" bash -c \
    "! grep -hE 'deb-systemd-invoke (start|restart|try-restart)' '$scratch'/control/p*"

if command -v lintian >/dev/null; then
    lintian --tag-display-limit 0 "$deb" >"$scratch/lintian" 2>&1 || true
    sed 's/^/     lintian: /' "$scratch/lintian"
    check "lintian: no errors" bash -c "! grep -q '^E:' '$scratch/lintian'"
else
    echo "skip lintian (not installed: apt-get install lintian)"
fi

[ "$install" = yes ] || { summary; exit "$status"; }

# Files of systemd/install.sh would shadow the package's (/etc/systemd/system comes before
# /usr/lib/systemd/system, /usr/local/bin before /usr/bin), and dpkg would ask about a
# config it did not install.
in_way=()
for f in /usr/local/bin/ehsd /usr/local/bin/ehsctl /usr/local/bin/ehs-sim \
    /usr/local/bin/ehs-node /usr/local/lib/ehsd /etc/systemd/system/ehsd.service \
    /etc/systemd/system/ehs-node.service; do
    if [ -e "$f" ]; then in_way+=("$f"); fi
done
if [ -e /etc/ehsd ] && ! dpkg-query -S /etc/ehsd/ehsd.toml >/dev/null 2>&1; then
    in_way+=(/etc/ehsd)
fi
if [ "${#in_way[@]}" -gt 0 ]; then
    echo "test-deb.sh: refusing to install the package: files of an earlier systemd/install.sh are in the way:" >&2
    printf '    %s\n' "${in_way[@]}" >&2
    echo "test-deb.sh: remove them first: systemd/install.sh --uninstall, then move /etc/ehsd aside" >&2
    exit 1
fi

units=(/usr/lib/systemd/system/ehsd.service /usr/lib/systemd/system/ehs-node.service)
bins=(/usr/bin/ehsd /usr/bin/ehsctl /usr/bin/ehs-sim /usr/bin/ehs-node)
owner_mode() { [ "$(stat -c '%U:%G %a' "$2")" = "$1" ]; }
check "apt-get install $(basename "$deb")" bash -c \
    "DEBIAN_FRONTEND=noninteractive apt-get install -y -q '$deb' >'$scratch/apt' 2>&1 || { cat '$scratch/apt'; false; }"
check "systemd-analyze verify ${units[*]}" bash -c \
    "out=\$(systemd-analyze verify ${units[*]} 2>&1) && [ -z \"\$out\" ] || { echo \"\$out\"; false; }"
check "the user ehsd and the groups ehsd, ehsd-operator exist" bash -c \
    "getent passwd ehsd >/dev/null && getent group ehsd >/dev/null && getent group ehsd-operator >/dev/null"
check "/etc/ehsd/ehsd.toml is root:ehsd 0640" owner_mode "root:ehsd 640" /etc/ehsd/ehsd.toml
for dir in /var/lib/ehsd /var/log/ehsd; do
    check "$dir is ehsd:ehsd 0750 (tmpfiles)" owner_mode "ehsd:ehsd 750" "$dir"
done
check "neither unit is enabled" bash -c \
    "! compgen -G '/etc/systemd/system/*.wants/ehs*.service' >/dev/null"
for b in "${bins[@]}"; do
    check "$b --help runs" bash -c "'$b' --help >/dev/null"
done
check "apt-get purge -y ehsd" bash -c \
    "DEBIAN_FRONTEND=noninteractive apt-get purge -y -q ehsd >'$scratch/apt' 2>&1 || { cat '$scratch/apt'; false; }"
for f in "${bins[@]}" "${units[@]}" /usr/lib/ehsd /usr/lib/sysusers.d/ehsd.conf \
    /usr/lib/tmpfiles.d/ehsd.conf /usr/lib/udev/rules.d/99-ehsd-cpu-latency.rules \
    /usr/share/doc/ehsd /etc/ehsd; do
    check "purged: $f is gone" test ! -e "$f"
done
check "purged: no statoverride left" bash -c "! dpkg-statoverride --list /etc/ehsd/ehsd.toml >/dev/null"
check "purged: dpkg knows no ehsd" bash -c "! dpkg-query -W -f '\${db:Status-Status}' ehsd 2>/dev/null | grep -qv not-installed"
summary
exit "$status"
