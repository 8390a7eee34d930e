#!/usr/bin/env bash
# Runs the fuzz campaigns of docs/fuzzing.md, one target at a time (one core), and prints one
# table row per target: executions, coverage (cov/ft of libFuzzer's last line), peak RSS,
# time, crashes. Usage: fuzz/run-campaigns.sh [TARGET…]   (default: every target)
#   RUNS (default 1000000) and MAX_TIME (seconds, default 1800) stop a campaign, whichever
#   comes first. The working corpus is fuzz/corpus/TARGET (not checked in), started from the
#   checked-in seeds fuzz/seeds/TARGET; a crash lands in fuzz/artifacts/TARGET/.
# The build is `--sanitizer none`: navcal and its dependencies are safe Rust (memory errors
# are out of reach), so a sanitizer would only slow the runs; `-a` keeps debug assertions
# and overflow checks on, as in the test build that replays the corpora.
set -euo pipefail
cd "$(dirname "$0")"
RUNS=${RUNS:-1000000}
MAX_TIME=${MAX_TIME:-1800}
BUILD=(--sanitizer none -a --codegen-units 16)
if [ $# -eq 0 ]; then
    set -- $(sed -n 's/^name = "\(.*\)"$/\1/p' Cargo.toml | grep -v '^navcal-fuzz$')
fi
mkdir -p logs
cargo +nightly fuzz build "${BUILD[@]}" "$@" 2>&1 | tail -1 >&2 || cargo +nightly fuzz build "${BUILD[@]}" >&2
for t in "$@"; do
    mkdir -p "corpus/$t" "seeds/$t"
    start=$(date +%s)
    touch "logs/$t.start"
    set +e
    cargo +nightly fuzz run "${BUILD[@]}" "$t" "corpus/$t" "seeds/$t" -- \
        -rss_limit_mb=1024 -malloc_limit_mb=1024 -timeout=10 \
        -runs="$RUNS" -max_total_time="$MAX_TIME" -print_final_stats=1 \
        > "logs/$t.log" 2>&1
    rc=$?
    set -e
    secs=$(( $(date +%s) - start ))
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "logs/$t.log" | tail -1)
    rss=$(sed -n 's/^stat::peak_rss_mb: *//p' "logs/$t.log" | tail -1)
    cov=$(grep -o 'cov: [0-9]* ft: [0-9]*' "logs/$t.log" | tail -1)
    crashes=$(find "artifacts/$t" -type f -newer "logs/$t.start" 2>/dev/null | wc -l)
    echo "| $t | ${execs:-?} | ${cov:-?} | ${rss:-?} MB | ${secs} s | exit $rc, ${crashes} artifact(s) |"
done
