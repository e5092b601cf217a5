#!/usr/bin/env bash
# Measures the ehs-rt selftest against cyclictest on this machine, back to back (each
# run DURATION s, both in the same minute; the order alternates between rounds), at
# SCHED_FIFO 80 and a 1 ms period, ROUNDS times.
# Prints p50/p99/max wake-up latency of both and the p99 ratio per round.
#
#   crates/ehs-rt/scripts/latency-compare.sh [DURATION_S [ROUNDS]]
#
# Needs root (or CAP_SYS_NICE + CAP_IPC_LOCK), cyclictest (Debian: rt-tests) and jq.
# cyclictest's histogram has 1 us buckets holding truncated latencies, so its p50/p99
# are read from the histogram and ours are floored to whole us for the ratio.
set -euo pipefail

duration=${1:-10}
rounds=${2:-1}
root=$(cd "$(dirname "$0")/../../.." && pwd)
for tool in cyclictest jq; do
    command -v "$tool" >/dev/null || { echo "latency-compare: $tool not found" >&2; exit 1; }
done
cargo build --quiet --release -p ehs-rt --example selftest --manifest-path "$root/Cargo.toml"
target_dir=$(cargo metadata --format-version 1 --no-deps --manifest-path "$root/Cargo.toml" | jq -r .target_directory)
selftest="$target_dir/release/examples/selftest"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# p50 p99 max (us) from cyclictest -q -h output; overflows count as above the range.
cyclictest_summary() {
    awk '
        /^[0-9]+ +[0-9]+/ { n = $1 + 0; count[n] = $2 + 0; total += $2; if (n > top) top = n }
        /^# Histogram Overflows:/ { overflow = $4 + 0 }
        /^# Max Latencies:/ { max = $4 + 0 }
        END {
            total += overflow
            split("0.50 0.99", qs, " ")
            for (i = 1; i <= 2; i++) {
                cum = 0; p[i] = "overflow"
                for (n = 0; n <= top; n++) { cum += count[n]; if (cum >= qs[i] * total) { p[i] = n; break } }
            }
            printf "%s %s %d\n", p[1], p[2], max
        }' "$1"
}

# The gate's exit status 2 (e.g. no PREEMPT_RT is only a warning, but a failed step is
# not) must not stop the comparison: the JSON is complete either way.
run_ours() {
    "$selftest" --duration "$duration" --priority 80 --period-us 1000 --json >"$tmp/ours.json" || [ $? -eq 2 ]
}
run_cyclictest() {
    cyclictest -m -p 80 -i 1000 -l $((duration * 1000)) -q -h 2000 >"$tmp/cyclictest.txt"
}

printf '%-6s %-10s %8s %8s %8s\n' round tool p50_us p99_us max_us
for round in $(seq 1 "$rounds"); do
    # Alternate which runs first, so that a drift in the machine's load favours neither.
    if [ $((round % 2)) -eq 1 ]; then
        run_ours
        run_cyclictest
    else
        run_cyclictest
        run_ours
    fi
    read -r o50 o99 omax < <(jq -r '.wakeup_latency_us | "\(.p50) \(.p99) \(.max)"' "$tmp/ours.json")
    read -r c50 c99 cmax < <(cyclictest_summary "$tmp/cyclictest.txt")
    printf '%-6s %-10s %8.1f %8.1f %8.1f\n' "$round" ehs-rt "$o50" "$o99" "$omax"
    printf '%-6s %-10s %8s %8s %8s\n' "$round" cyclictest "$c50" "$c99" "$cmax"
    awk -v o="$o99" -v c="$c99" -v r="$round" \
        'BEGIN { if (c > 0) printf "%-6s p99 ratio ehs-rt/cyclictest (whole us) = %d/%d = %.2f\n", r, int(o), c, int(o) / c }'
done
