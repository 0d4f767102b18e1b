#!/usr/bin/env bash
# Benchmark, not a test: runs `gridslam run` on the CARMEN logs (release build) a few times and
# prints the per-stage seconds from each report.json.
# Usage: scripts/bench_pipeline.sh [REPEATS]   (data: $GRIDSLAM_DATA or ../shared/datasets)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
data=${GRIDSLAM_DATA:-../shared/datasets}
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for log in aces intel; do
  for i in $(seq "$repeats"); do
    ./target/release/gridslam run "$data/carmen/radish_slamevaluation/$log.clf.bz2" --out "$out/$log" --quiet
    python3 - "$out/$log/report.json" "$log" "$i" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
stages = "  ".join(f"{k} {v:.3f}" for k, v in r["stages"].items())
print(f"{sys.argv[2]:6} run {sys.argv[3]}: total {r['total_seconds']:.3f} s  |  {stages}")
PY
  done
done
