#!/usr/bin/env bash
# Writes every output the byte-identity checks compare (Intel, ACES, MIT CSAIL, the demo, KITTI
# 00 10..16 and 01 0..10, the shared pose graphs) into OUT, then prints one sha256 per file
# (report.json and the demo's timings aside). Usage: scripts/compare_outputs.sh BIN OUT > sums
set -euo pipefail
bin=$1
out=$2
data=${GRIDSLAM_DATA:-$(dirname "$0")/../../shared/datasets}
mkdir -p "$out"
for log in intel aces mit-csail; do
  "$bin" run "$data/carmen/radish_slamevaluation/$log.clf.bz2" --quiet --out "$out/$log" >/dev/null
done
"$bin" demo --out "$out/demo" --json | python3 -c 'import json,sys; d=json.load(sys.stdin); d.pop("seconds",None); print(json.dumps(d,sort_keys=True))' > "$out/demo.json"
"$bin" kitti "$data/kitti/sequences/00" --gt "$data/kitti/poses/00.txt" --frames 10..16 --out "$out/kitti00" --json > /dev/null
"$bin" kitti "$data/kitti/sequences/01" --gt "$data/kitti/poses/01.txt" --frames 0..10 --out "$out/kitti01" --json > /dev/null
"$bin" kitti "$data/kitti/sequences/00" --gt "$data/kitti/poses/00.txt" --frames 10..16 --loop-closure --out "$out/kitti00lc" --json > /dev/null
mkdir -p "$out/posegraph"
for g in "$data"/posegraph/2d/*.g2o "$data"/posegraph/3d/*.g2o; do
  "$bin" posegraph "$g" --out "$out/posegraph/$(basename "$g")" --json > /dev/null
done
cd "$out"
find . -type f ! -name report.json ! -name '*.rrd' | sort | xargs sha256sum
