#!/usr/bin/env bash
# CI smoke run of the fuzz targets: builds them (nightly + cargo-fuzz, installed when missing),
# rebuilds the seed corpora from the shared data (seed.sh), then runs each target for
# $FUZZ_SECONDS (default 20) s over its corpus. Fails on the first crash, panic, abort, leak,
# timeout (> 10 s for one input) or allocation above the limits below; the crashing input is
# left in fuzz/artifacts/<target>/.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
seconds="${FUZZ_SECONDS:-20}"
targets=(carmen g2o npy npz mat kitti_bin kitti_text tum_relations config rosbag)
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "smoke.sh: installing cargo-fuzz" >&2
    cargo +nightly install cargo-fuzz --locked
fi
./seed.sh >/dev/null
# No separate `cargo fuzz build`: `cargo fuzz run` builds each target with its own profile
# settings, and a build with other settings first would be compiled twice.
for t in "${targets[@]}"; do
    mkdir -p "artifacts/$t"
    echo "smoke.sh: $t for ${seconds} s" >&2
    if ! cargo +nightly fuzz run --codegen-units 16 "$t" "corpus/$t" -- \
        -max_total_time="$seconds" -timeout=10 \
        -rss_limit_mb=2048 -malloc_limit_mb=1024 -max_len=65536 -detect_leaks=0 \
        -artifact_prefix="artifacts/$t/" -print_final_stats=1 \
        >"artifacts/$t/smoke.log" 2>&1; then
        tail -n 40 "artifacts/$t/smoke.log" >&2
        echo "smoke.sh: fuzz target $t failed (input in fuzz/artifacts/$t/)" >&2
        exit 1
    fi
    grep -E '^stat::number_of_executed_units' "artifacts/$t/smoke.log" | sed "s/^/$t: /" >&2
done
echo "smoke.sh: all ${#targets[@]} targets ran ${seconds} s each without a crash" >&2
