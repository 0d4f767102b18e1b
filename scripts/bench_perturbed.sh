#!/usr/bin/env bash
# The whole benchmark (scripts/bench_logs.sh) four times: as configured, and under three
# perturbations of unrelated parameters by 0.2-2 % (refine_threshold_m 0.1 -> 0.101,
# translation_prior_weight 5 -> 4.99, min_translation_m 0.05 -> 0.051). Not a test.
#
# Why: one run of the table cannot judge a change. A scan matched into a slightly different
# basin changes the map every later scan meets, so single logs move by more than most changes
# do: measured in session 11 with the defaults, MIT CSAIL's optimised ATE spans 0.39-0.72 m
# and edmonton-s3's 0.23-0.67 m under these perturbations alone. Judge a change by the
# per-log means this prints (scripts/aggregate_bench.py), not by one table.
#
# Usage: scripts/bench_perturbed.sh WORK_DIR   (GRIDSLAM_BIN, GRIDSLAM_DATA, LOGS, SEEDS as for
#        bench_logs.sh; GRIDSLAM_CONFIG=FILE is the configuration perturbed, and must not set
#        the three keys above). Writes WORK_DIR/run-{0,1,2,3}.md and prints the aggregate.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 1 ] || { echo "usage: scripts/bench_perturbed.sh WORK_DIR" >&2; exit 2; }
work=$1
mkdir -p "$work"
base=${GRIDSLAM_CONFIG:-}
perturbations=("" "refine_threshold_m = 0.101" "translation_prior_weight = 4.99" "min_translation_m = 0.051")
tables=()
for i in "${!perturbations[@]}"; do
  config=$work/config-$i.toml
  python3 - "$base" "$config" "${perturbations[$i]}" <<'PY'
import re, sys
base, out, line = sys.argv[1], sys.argv[2], sys.argv[3]
text = open(base).read() if base else ""
if line:
    key = line.split("=")[0].strip()
    if re.search(rf"^\s*{key}\s*=", text, re.M):
        sys.exit(f"error: {base}: sets {key}, which bench_perturbed.sh perturbs")
    header = "[matching.registration]"
    if re.search(rf"^\s*\[matching\.registration\]\s*$", text, re.M):
        text = re.sub(r"^\s*\[matching\.registration\]\s*$", header + "\n" + line, text, count=1, flags=re.M)
    else:
        text += f"\n{header}\n{line}\n"
open(out, "w").write(text)
PY
  GRIDSLAM_CONFIG=$config scripts/bench_logs.sh "$work/run-$i" > "$work/run-$i.md"
  tables+=("$work/run-$i.md")
done
python3 scripts/aggregate_bench.py "${tables[@]}"
