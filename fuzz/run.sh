#!/usr/bin/env bash
# Runs one fuzz target for RUNS executions (default 1e6) at the lowest priority, one
# libFuzzer job, with the limits of docs/reliability.md ("Fuzzing"); the log goes to
# fuzz/logs/TARGET.log and ends with libFuzzer's final stats. From the repository root:
#   fuzz/run.sh qp            # or scenario, reference_csv, controller_step
#   fuzz/run.sh qp 20000      # a quick check
set -euo pipefail
target=${1:?usage: fuzz/run.sh TARGET [RUNS] [MAX_TOTAL_TIME_S]}
runs=${2:-1000000}
max_time=${3:-7200}
cd "$(dirname "$0")"
# cargo-fuzz, pinned (its lock file too): installed on first use on a fresh machine.
CARGO_FUZZ_VERSION=0.13.1
if [[ "$(cargo fuzz --version 2>/dev/null)" != "cargo-fuzz $CARGO_FUZZ_VERSION" ]]; then
    cargo install cargo-fuzz --version "$CARGO_FUZZ_VERSION" --locked
fi
mkdir -p logs "corpus/$target"
# The seed corpus: the shipped scenarios and reference CSVs.
case "$target" in
    scenario) cp -n ../scenarios/*.toml "corpus/$target/" ;;
    reference_csv) cp -n ../scenarios/*.csv "corpus/$target/" ;;
esac
exec nice -n 19 cargo +nightly fuzz run --sanitizer none "$target" "corpus/$target" -- \
    -runs="$runs" -max_total_time="$max_time" -rss_limit_mb=2048 -timeout=10 \
    -print_final_stats=1 >"logs/$target.log" 2>&1
