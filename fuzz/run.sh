#!/usr/bin/env bash
# One documented fuzz run of one target: ./run.sh TARGET [libFuzzer flags...], e.g.
#   ./run.sh carmen -runs=1000000        (the README's >= 1 M executions)
#   ./run.sh g2o -max_total_time=600
# Runs the built binary (`cargo +nightly fuzz build --codegen-units 16` first; $FUZZ_BIN
# overrides its folder) as a single libFuzzer process (one core) with the README's limits;
# log in artifacts/TARGET/run.log, crashing inputs in artifacts/TARGET/.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
t="$1"
shift
bin="${FUZZ_BIN:-target/x86_64-unknown-linux-gnu/release}/$t"
mkdir -p "artifacts/$t" "corpus/$t"
set +e
"$bin" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 -max_len=65536 -detect_leaks=0 \
    -artifact_prefix="artifacts/$t/" -print_final_stats=1 "$@" "corpus/$t" >"artifacts/$t/run.log" 2>&1
rc=$?
set -e
grep -E '^(==[0-9]+==|SUMMARY|stat::|Done|.*panicked|.*(deadly|timeout|out-of-memory))' "artifacts/$t/run.log" || true
echo "$t: exit $rc"
exit "$rc"
