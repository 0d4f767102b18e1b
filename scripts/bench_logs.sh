#!/usr/bin/env bash
# Benchmark over every log (issue #13), not a test: one markdown table of ATE (odometry / ICP /
# optimised), ACES relations, ICP fallbacks, loop closures accepted, seconds, ms per scan and
# peak memory, with the current default configuration (release build).
#
# - Raw logs with a GMapping reference: Intel, ACES, MIT CSAIL, scored with
#   `gridslam eval ate corrected_stachniss/NAME-corrected.log.gz TRAJ --raw RAW_LOG`
#   (ACES also with `gridslam eval relations` against aces.relations).
# - The six corrected-only buildings (seattle, orebro, edmonton, freiburg-101, acapulco,
#   belgioioso) at seeds 1 2 3: `gridslam simulate --from-log` (default odometry corruption),
#   scored against its groundtruth.tum.
# Seconds: wall time of `gridslam run` (report.json total_seconds); peak memory: max RSS from
# /usr/bin/time -v (apt-get install time).
#
# Usage: scripts/bench_logs.sh [WORK_DIR]   (data: $GRIDSLAM_DATA or ../shared/datasets;
#        SEEDS="1 2 3" and LOGS="intel aces ..." narrow the set; GRIDSLAM_BIN=PATH runs that
#        binary instead of building this tree; GRIDSLAM_CONFIG=FILE passes --config FILE to every
#        run; SIM_FLAGS="..." passes more flags to `gridslam simulate`, e.g. every corruption
#        at 0 for the scan matcher's error alone: SIM_FLAGS="--turn-scale 1 --distance-scale 1
#        --curvature-per-m 0 --distance-noise-per-m 0 --turn-noise-per-rad 0
#        --turn-noise-per-m 0"; a given WORK_DIR is kept)
set -euo pipefail
cd "$(dirname "$0")/.."
data=${GRIDSLAM_DATA:-../shared/datasets}
raw_dir=$data/carmen/radish_slamevaluation
ref_dir=$data/carmen/corrected_stachniss
seeds=${SEEDS:-"1 2 3"}
logs=${LOGS:-"intel aces mit-csail seattle orebro edmonton freiburg-101 acapulco belgioioso"}
[ -x /usr/bin/time ] || { echo "error: /usr/bin/time missing (apt-get install time)" >&2; exit 1; }
if [ -n "${GRIDSLAM_BIN:-}" ]; then
  bin=$GRIDSLAM_BIN
else
  bin=$PWD/target/release/gridslam
  cargo build --release --quiet
fi
if [ $# -ge 1 ]; then
  work=$1
  mkdir -p "$work"
else
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi
rows=$work/rows.jsonl
: > "$rows"

# run_one NAME LOG GROUND_TRUTH [RAW_LOG [RELATIONS]]: runs, scores and appends one JSON row.
run_one() {
  local name=$1 log=$2 gt=$3 raw=${4:-} relations=${5:-}
  local dir=$work/$name
  rm -rf "$dir" && mkdir -p "$dir"
  local status=ok
  if ! /usr/bin/time -v -o "$dir/time.txt" "$bin" run "$log" --out "$dir/out" --quiet \
      ${GRIDSLAM_CONFIG:+--config "$GRIDSLAM_CONFIG"} \
      > "$dir/run.log" 2>&1; then
    status="run failed: $(tail -n 1 "$dir/run.log")"
  fi
  for t in odometry icp optimized; do
    "$bin" eval ate "$gt" "$dir/out/trajectory_$t.tum" ${raw:+--raw "$raw"} --json \
      > "$dir/ate_$t.json" 2>> "$dir/eval.log" || echo '{}' > "$dir/ate_$t.json"
  done
  if [ -n "$relations" ]; then
    "$bin" eval relations "$dir/out/trajectory_optimized.tum" "$relations" --json \
      > "$dir/relations.json" 2>> "$dir/eval.log" || echo '{}' > "$dir/relations.json"
  fi
  python3 - "$dir" "$name" "$status" >> "$rows" <<'PY'
import json, os, re, sys
d, name, status = sys.argv[1:4]
def load(f):
    try:
        return json.load(open(os.path.join(d, f)))
    except (OSError, ValueError):
        return {}
rep = load("out/report.json")
rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", open(os.path.join(d, "time.txt")).read())
print(json.dumps({
    "name": name, "status": status,
    "ate": {t: load(f"ate_{t}.json").get("ate_rmse_m") for t in ("odometry", "icp", "optimized")},
    "relations_m": load("relations.json").get("trans_mean_m"),
    "scans": rep.get("scans"), "fallbacks": rep.get("icp_fallbacks"),
    "closures": rep.get("loop_closures", {}).get("accepted"),
    "seconds": rep.get("total_seconds"),
    "peak_mb": int(rss.group(1)) / 1024 if rss else None,
}))
PY
  echo "done: $name" >&2
}

for log in $logs; do
  case $log in
    intel|aces|mit-csail)
      ref=$log; [ "$log" = mit-csail ] && ref=csail
      rel=; [ "$log" = aces ] && rel=$raw_dir/aces.relations
      run_one "$log" "$raw_dir/$log.clf.bz2" "$ref_dir/$ref-corrected.log.gz" \
        "$raw_dir/$log.clf.bz2" "$rel"
      ;;
    *)
      for seed in $seeds; do
        sim=$work/sim-$log-$seed
        "$bin" simulate --from-log "$ref_dir/$log-corrected.log.gz" --out "$sim" --seed "$seed" \
          ${SIM_FLAGS:-} > /dev/null
        run_one "$log-s$seed" "$sim/log.clf" "$sim/groundtruth.tum"
      done
      ;;
  esac
done

python3 - "$rows" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def f(v, fmt):
    return "–" if v is None else format(v, fmt)
print("| log | scans | ATE odometry m | ATE ICP m | ATE optimised m | ACES relations m | ICP fallbacks | closures accepted | s | ms/scan | peak MB |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for r in rows:
    a = r["ate"]
    fb = "–" if r["fallbacks"] is None else f'{r["fallbacks"]} ({100 * r["fallbacks"] / r["scans"]:.0f} %)'
    ms = None if not r["scans"] or r["seconds"] is None else 1000 * r["seconds"] / r["scans"]
    name = r["name"] if r["status"] == "ok" else f'{r["name"]} ({r["status"]})'
    print(f'| {name} | {f(r["scans"], "d")} | {f(a["odometry"], ".3f")} | {f(a["icp"], ".3f")} | '
          f'{f(a["optimized"], ".3f")} | {f(r["relations_m"], ".4f")} | {fb} | {f(r["closures"], "d")} | '
          f'{f(r["seconds"], ".1f")} | {f(ms, ".1f")} | {f(r["peak_mb"], ".0f")} |')
PY
