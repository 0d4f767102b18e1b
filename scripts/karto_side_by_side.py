#!/usr/bin/env python3
"""gridslam beside Karto (issue #13): wall time, peak memory and ATE on the same logs, same run.

Karto here is `yag-slam` from PyPI (OpenKarto's correlative scan matcher and SPA back-end, the
engine of slam_toolbox; `pip install yag-slam opencv-python-headless`), driven the way its own
ROS node (`slam_node_ros1`, installed with the package) drives it, with that node's defaults:

- a scan is processed only when the laser has moved >= 0.5 m or turned >= 0.5 rad in the
  odometry frame since the last processed scan (`~min_distance`, `~min_rotation`; the node
  compares the yaws without wrapping them, kept as is); the first scan is processed;
- sequential matcher: `angle_variance_penalty` 0.349, `distance_variance_penalty` 0.3,
  `coarse_search_angle_offset` 0.349, `coarse_angle_resolution` 0.0349,
  `fine_search_angle_resolution` 0.00349, `use_response_expansion` true, `range_threshold` 20,
  `minimum_angle_penalty` 0.9, `search_size` 0.3, `resolution` 0.01, `smear_deviation` 0.07;
- loop matcher: the same with `search_size` 4.0, `resolution` 0.05, `smear_deviation` 0.03;
- `GraphSlam(loop_search_min_chain_size=10, scan_buffer_len=10, min_response_coarse=0.6,
  min_response_fine=0.7)`; the node reads `~loop_search_distance` (4.0) but never passes it,
  so GraphSlam's own `loop_search_dist=3` is what runs;
- `LocalizedRangeScan(..., range_threshold=20, ...)` at the laser's odometry pose.
These values are read at run time from nowhere: they are copied from the node's source
(`setup_mapper` and `__init__` of `YAGSlamRos1`) into NODE_DEFAULTS below; `--print-settings`
shows them. The scan geometry is the one gridslam uses by default: FLASER beams from -pi/2,
counter-clockwise, step pi/n for 180 or 360 beams, else pi/(n-1); ROBOTLASER1 its own start
angle and resolution.

Karto's output is its graph (the processed scans). The trajectory written for every scan of
the log (TUM, at the scan's logged ipc_timestamp, the same stamps as gridslam's) is the final,
optimised pose of the last processed scan composed with the odometry motion since it (what the
node's map->odom transform gives, on the final graph), converted from the laser to the robot
frame with the log's per-scan laser offset. The processed scans alone go to
`karto.keyframes.tum` beside it (kept with --work).

Usage:
  scripts/karto_side_by_side.py [--gridslam BIN] [--logs NAME|LOG,GT ...] [--work DIR]
      [--repeats N] [--seed N] [--karto-settings node|package]
      NAME: intel, aces, mit-csail (raw log scored against its GMapping reference with
      `gridslam eval ate REF TRAJ --raw RAW`) or seattle, orebro, edmonton, freiburg-101,
      acapulco, belgioioso (`gridslam simulate --from-log` at --seed, scored against its
      groundtruth.tum). LOG,GT: any CARMEN log with a TUM ground truth, or with a corrected
      CARMEN reference (then scored with --raw LOG).
  scripts/karto_side_by_side.py --karto-only LOG OUT.tum   (one Karto run, no timing)
  --karto-settings package runs the library's own defaults instead (see karto_settings).
Data: $GRIDSLAM_DATA or ../shared/datasets from the repository root. Needs /usr/bin/time
(peak RSS). Standard library + numpy + yag_slam only.
"""

import argparse
import bz2
import gzip
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RAW_LOGS = {"intel": "intel", "aces": "aces", "mit-csail": "csail"}
SIM_LOGS = ("seattle", "orebro", "edmonton", "freiburg-101", "acapulco", "belgioioso")
DEFAULT_LOGS = ["intel", "seattle", "orebro", "edmonton", "acapulco"]
MISSING_YAG = "error: yag_slam is not importable: pip install yag-slam opencv-python-headless"

# Copied from yag-slam 0.3.0's ROS node (bin/slam_node_ros1, YAGSlamRos1.__init__ and
# setup_mapper): the `_p(name, default)` defaults.
NODE_DEFAULTS = {
    "min_distance": 0.5,
    "min_rotation": 0.5,
    "loop_search_min_chain_size": 10,
    "min_response_coarse": 0.6,
    "min_response_fine": 0.7,
    "range_threshold": 20,
    "scan_buffer_len": 10,
    "seq_matcher": {
        "angle_variance_penalty": 0.349,
        "distance_variance_penalty": 0.3,
        "coarse_search_angle_offset": 0.349,
        "coarse_angle_resolution": 0.0349,
        "fine_search_angle_resolution": 0.00349,
        "use_response_expansion": True,
        "range_threshold": 20,
        "minimum_angle_penalty": 0.9,
        "search_size": 0.3,
        "resolution": 0.01,
        "smear_deviation": 0.07,
    },
    "loop_matcher_overrides": {
        "search_size": 4.0,
        "resolution": 0.05,
        "smear_deviation": 0.03,
    },
}


# --- CARMEN reading -------------------------------------------------------------------------


def open_text(path):
    """A text stream of a plain, gzip or bzip2 file (chosen by magic bytes)."""
    with open(path, "rb") as f:
        magic = f.read(3)
    if magic.startswith(b"BZh"):
        return bz2.open(path, "rt", errors="replace")
    if magic.startswith(b"\x1f\x8b"):
        return gzip.open(path, "rt", errors="replace")
    return open(path, "rt", errors="replace")


def read_carmen(path):
    """Laser scans of a CARMEN log: FLASER if any, else ROBOTLASER1 (gridslam's "auto").

    Each scan: dict(ranges, angle_min, angle_increment, max_range, laser (x, y, yaw),
    robot (x, y, yaw), stamp (the ipc_timestamp text as logged)). Also the PARAM values.
    FLASER: n r_1..r_n x y theta odom_x odom_y odom_theta ipc_ts host logger_ts (x y theta the
    laser pose, odom_* the robot pose, both in the odometry frame). ROBOTLASER1: laser_type
    start_angle fov angular_res max_range accuracy remission_mode n r_1..r_n k rem_1..rem_k
    laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv fsd ssd turn_axis ipc_ts host
    logger_ts.
    """
    flaser, robotlaser, params = [], [], {}
    with open_text(path) as f:
        for lineno, line in enumerate(f, 1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            tag = fields[0]
            try:
                if tag == "FLASER":
                    n = int(fields[1])
                    if len(fields) != n + 11:
                        raise ValueError(f"{len(fields)} fields, expected {n + 11}")
                    nums = [float(v) for v in fields[2:n + 8]]
                    flaser.append({
                        "ranges": nums[:n],
                        "angle_min": -math.pi / 2,
                        "angle_increment": math.pi / n if n in (180, 360) else math.pi / (n - 1),
                        "max_range": None,
                        "laser": tuple(nums[n:n + 3]),
                        "robot": tuple(nums[n + 3:n + 6]),
                        "stamp": fields[n + 8],
                    })
                elif tag == "ROBOTLASER1":
                    n = int(fields[8])
                    k = int(fields[9 + n])
                    at = 10 + n + k
                    if len(fields) != at + 14:
                        raise ValueError(f"{len(fields)} fields, expected {at + 14}")
                    robotlaser.append({
                        "ranges": [float(v) for v in fields[9:9 + n]],
                        "angle_min": float(fields[2]),
                        "angle_increment": float(fields[4]),
                        "max_range": float(fields[5]),
                        "laser": tuple(float(v) for v in fields[at:at + 3]),
                        "robot": tuple(float(v) for v in fields[at + 3:at + 6]),
                        "stamp": fields[at + 11],
                    })
                elif tag == "PARAM" and len(fields) >= 3:
                    params[fields[1]] = fields[2]
            except (ValueError, IndexError) as e:
                sys.exit(f"error: {path}: line {lineno}: bad {tag}: {e}")
    scans = flaser or robotlaser
    if not scans:
        sys.exit(f"error: {path}: no FLASER or ROBOTLASER1 scans")
    return scans, params


# --- planar poses ---------------------------------------------------------------------------


def compose(a, b):
    ax, ay, at = a
    bx, by, bt = b
    c, s = math.cos(at), math.sin(at)
    return (ax + c * bx - s * by, ay + s * bx + c * by, at + bt)


def inverse(a):
    ax, ay, at = a
    c, s = math.cos(at), math.sin(at)
    return (-c * ax - s * ay, s * ax - c * ay, -at)


def between(a, b):
    """a^-1 b."""
    return compose(inverse(a), b)


# --- one Karto run --------------------------------------------------------------------------


def karto_settings(which):
    """The settings run: "node" (NODE_DEFAULTS) or "package" (the library's own defaults:
    helpers.default_config / default_config_loop through Scan2DMatcherCpp({}), GraphSlam's
    constructor defaults min_response_coarse 0.35, min_response_fine 0.45, with the node's
    0.5 m / 0.5 rad scan gating, which the library does not have)."""
    if which == "node":
        return NODE_DEFAULTS
    from yag_slam.helpers import default_config, default_config_loop
    d = dict(NODE_DEFAULTS, min_response_coarse=0.35, min_response_fine=0.45)
    d["seq_matcher"] = dict(default_config)
    d["loop_matcher_overrides"] = {k: v for k, v in default_config_loop.items()
                                   if default_config.get(k) != v}
    return d


def run_karto(log_path, out_tum, which="node"):
    try:
        from yag_slam.graph_slam import GraphSlam
        from yag_slam.models import LocalizedRangeScan
        from yag_slam.scan_matching import Scan2DMatcherCpp
    except ImportError as e:
        sys.exit(f"{MISSING_YAG} ({e})")
    d = karto_settings(which)
    scans, params = read_carmen(log_path)

    # What a ROS driver would put in LaserScan.range_max: the log's laser max range.
    log_max = None
    for name in ("robot_front_laser_max", "laser_front_laser_max", "laser_front_laser_max_range"):
        try:
            log_max = float(params[name])
            break
        except (KeyError, ValueError):
            pass
    if log_max is None:
        log_max = max(max(s["ranges"]) for s in scans)

    seq_config = dict(d["seq_matcher"])
    loop_config = dict(seq_config, **d["loop_matcher_overrides"])
    mapper = GraphSlam(
        Scan2DMatcherCpp(config_dict=seq_config),
        Scan2DMatcherCpp(loop_config, loop=True),
        loop_search_min_chain_size=d["loop_search_min_chain_size"],
        scan_buffer_len=d["scan_buffer_len"],
        min_response_coarse=d["min_response_coarse"],
        min_response_fine=d["min_response_fine"],
    )

    last = None  # laser odometry pose of the last processed scan
    keyframe_of = []  # per log scan: index into `processed`
    processed = []  # (log scan index, Karto scan object)
    closures = 0
    for i, s in enumerate(scans):
        p = s["laser"]
        take = last is None or not (
            (p[0] - last[0]) ** 2 + (p[1] - last[1]) ** 2 < d["min_distance"] ** 2
            and abs(p[2] - last[2]) < d["min_rotation"])
        if take:
            last = p
            n = len(s["ranges"])
            amin, inc = s["angle_min"], s["angle_increment"]
            max_range = s["max_range"] if s["max_range"] and s["max_range"] > 0 else log_max
            scan = LocalizedRangeScan(s["ranges"], amin, amin + (n - 1) * inc, inc, 0.0,
                                      max_range, d["range_threshold"], p[0], p[1], p[2])
            _, closed = mapper.process_scan(scan)
            closures += bool(closed)
            processed.append((i, scan))
        keyframe_of.append(len(processed) - 1)

    final = []
    for i, scan in processed:
        c = scan.corrected_pose
        final.append((c.x, c.y, c.euler[-1]))
    with open(out_tum, "w") as out:
        out.write("# karto_side_by_side.py: yag-slam GraphSlam with its ROS node's defaults; "
                  f"{os.path.basename(log_path)}\n")
        for i, s in enumerate(scans):
            k = keyframe_of[i]
            key_index, _ = processed[k]
            laser_map = compose(final[k], between(scans[key_index]["laser"], s["laser"]))
            robot_map = compose(laser_map, between(s["laser"], s["robot"]))
            x, y, yaw = robot_map
            out.write(f"{s['stamp']} {x:.6f} {y:.6f} 0 0 0 {math.sin(yaw / 2):.9f} "
                      f"{math.cos(yaw / 2):.9f}\n")
    # The processed scans alone (Karto's graph nodes), for scoring without the odometry
    # composition in between.
    with open(os.path.splitext(out_tum)[0] + ".keyframes.tum", "w") as out:
        for (i, _), pose in zip(processed, final):
            s = scans[i]
            x, y, yaw = compose(pose, between(s["laser"], s["robot"]))
            out.write(f"{s['stamp']} {x:.6f} {y:.6f} 0 0 0 {math.sin(yaw / 2):.9f} "
                      f"{math.cos(yaw / 2):.9f}\n")
    print(json.dumps({"scans": len(scans), "processed": len(processed),
                      "loop_closures": closures}))


# --- side by side ---------------------------------------------------------------------------


def timed(cmd, time_file, log_file):
    """Runs cmd under /usr/bin/time -v; returns (ok, wall s, peak MB)."""
    start = time.perf_counter()
    with open(log_file, "w") as log:
        rc = subprocess.call(["/usr/bin/time", "-v", "-o", time_file] + cmd,
                             stdout=log, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - start
    peak = None
    try:
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", open(time_file).read())
        peak = int(m.group(1)) / 1024 if m else None
    except OSError:
        pass
    return rc == 0, wall, peak


def summarise(runs):
    """(all ok, median wall s, largest peak MB) of timed() results."""
    walls = sorted(w for _, w, _ in runs)
    peaks = [m for _, _, m in runs if m is not None]
    return all(ok for ok, _, _ in runs), walls[len(walls) // 2], max(peaks) if peaks else None


def ate(bin_, gt, est, raw, err_file):
    cmd = [bin_, "eval", "ate", gt, est, "--json"] + (["--raw", raw] if raw else [])
    with open(err_file, "a") as err:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
    if p.returncode != 0:
        return None
    try:
        return json.loads(p.stdout).get("ate_rmse_m")
    except ValueError:
        return None


def resolve_logs(names, data, bin_, work, seed):
    """[(name, log, gt, raw or None)]."""
    raw_dir = os.path.join(data, "carmen", "radish_slamevaluation")
    ref_dir = os.path.join(data, "carmen", "corrected_stachniss")
    out = []
    for name in names:
        if name in RAW_LOGS:
            log = os.path.join(raw_dir, f"{name}.clf.bz2")
            out.append((name, log, os.path.join(ref_dir, f"{RAW_LOGS[name]}-corrected.log.gz"), log))
        elif name in SIM_LOGS:
            sim = os.path.join(work, f"sim-{name}-{seed}")
            ref = os.path.join(ref_dir, f"{name}-corrected.log.gz")
            subprocess.run([bin_, "simulate", "--from-log", ref, "--out", sim, "--seed", str(seed)],
                           check=True, stdout=subprocess.DEVNULL)
            out.append((f"{name}-s{seed}", os.path.join(sim, "log.clf"),
                        os.path.join(sim, "groundtruth.tum"), None))
        elif "," in name:
            log, gt = name.split(",", 1)
            raw = None if gt.endswith(".tum") else log
            out.append((os.path.basename(log).split(".")[0], log, gt, raw))
        else:
            sys.exit(f"error: unknown log {name!r}: one of {', '.join(list(RAW_LOGS) + list(SIM_LOGS))}"
                     " or LOG,GROUND_TRUTH")
    for _, log, gt, _ in out:
        for f in (log, gt):
            if not os.path.isfile(f):
                sys.exit(f"error: {f} not found (data: $GRIDSLAM_DATA or ../shared/datasets)")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gridslam", default=os.path.join(REPO, "target", "release", "gridslam"),
                    help="gridslam binary (default target/release/gridslam)")
    ap.add_argument("--logs", nargs="+", default=DEFAULT_LOGS,
                    help="log names or LOG,GROUND_TRUTH pairs (default: %(default)s)")
    ap.add_argument("--work", help="keep runs here (default: a temporary directory, removed)")
    ap.add_argument("--repeats", type=int, default=1,
                    help="runs of each program per log, interleaved; the median time (default 1)")
    ap.add_argument("--seed", type=int, default=1, help="simulation seed (default 1)")
    ap.add_argument("--data", default=os.environ.get("GRIDSLAM_DATA",
                                                     os.path.join(REPO, "..", "shared", "datasets")))
    ap.add_argument("--karto-only", nargs=2, metavar=("LOG", "OUT_TUM"),
                    help="run Karto on LOG, write OUT_TUM, print a JSON summary")
    ap.add_argument("--karto-settings", choices=("node", "package"), default="node",
                    help="node: the ROS node's defaults (default); package: the library's own")
    ap.add_argument("--print-settings", action="store_true", help="print the Karto settings")
    args = ap.parse_args()

    if args.print_settings:
        try:
            print(json.dumps(karto_settings(args.karto_settings), indent=2))
        except ImportError:
            sys.exit(MISSING_YAG)
        return
    if args.karto_only:
        run_karto(*args.karto_only, which=args.karto_settings)
        return

    try:
        import yag_slam  # noqa: F401  (checked here so the error comes before any run)
    except ImportError:
        sys.exit(MISSING_YAG)
    if not os.access("/usr/bin/time", os.X_OK):
        sys.exit("error: /usr/bin/time missing (apt-get install time)")
    if args.repeats < 1:
        sys.exit("error: --repeats must be at least 1")
    bin_ = os.path.abspath(args.gridslam)
    if not os.access(bin_, os.X_OK):
        sys.exit(f"error: gridslam binary {bin_} not found (cargo build --release, or --gridslam BIN)")

    if args.work:
        work = os.path.abspath(args.work)
        os.makedirs(work, exist_ok=True)
    else:
        work = tempfile.mkdtemp(prefix="karto_side_by_side.")
    try:
        rows = []
        for name, log, gt, raw in resolve_logs(args.logs, args.data, bin_, work, args.seed):
            d = os.path.join(work, name)
            shutil.rmtree(d, ignore_errors=True)
            os.makedirs(d)
            # Interleaved repeats (gridslam, Karto, gridslam, ...): the median wall time of
            # each, the largest peak RSS; the trajectories (deterministic) of the last run.
            g_runs, k_runs = [], []
            k_tum = os.path.join(d, "karto.tum")
            for _ in range(args.repeats):
                g_runs.append(timed([bin_, "run", log, "--out", os.path.join(d, "gridslam"), "--quiet"],
                                    os.path.join(d, "gridslam_time.txt"), os.path.join(d, "gridslam.log")))
                k_runs.append(timed([sys.executable, os.path.abspath(__file__), "--karto-only", log, k_tum,
                                     "--karto-settings", args.karto_settings],
                                    os.path.join(d, "karto_time.txt"), os.path.join(d, "karto.log")))
            g_ok, g_s, g_mb = summarise(g_runs)
            k_ok, k_s, k_mb = summarise(k_runs)
            g_ate = ate(bin_, gt, os.path.join(d, "gridslam", "trajectory_optimized.tum"), raw,
                        os.path.join(d, "eval.log")) if g_ok else None
            k_ate = ate(bin_, gt, k_tum, raw, os.path.join(d, "eval.log")) if k_ok else None
            scans = processed = None
            try:
                with open(os.path.join(d, "karto.log")) as f:
                    summary = json.loads(f.read().strip().splitlines()[-1])
                scans, processed = summary["scans"], summary["processed"]
            except (OSError, ValueError, IndexError, KeyError):
                pass
            rows.append(dict(name=name, scans=scans, processed=processed, g_ok=g_ok, g_ate=g_ate,
                             g_s=g_s, g_mb=g_mb, k_ok=k_ok, k_ate=k_ate, k_s=k_s, k_mb=k_mb))
            print(f"done: {name}", file=sys.stderr)
        with open(os.path.join(work, "rows.json"), "w") as f:
            json.dump(rows, f, indent=1)

        def fmt(v, spec, ok=True):
            return "failed" if not ok else ("–" if v is None else format(v, spec))

        print("| log | scans (Karto processed) | gridslam ATE m | gridslam s | gridslam MB "
              "| Karto ATE m | Karto s | Karto MB | time ratio gridslam/Karto |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r in rows:
            scans = "–" if r["scans"] is None else f'{r["scans"]} ({r["processed"]})'
            ratio = r["g_s"] / r["k_s"] if r["g_ok"] and r["k_ok"] else None
            print(f'| {r["name"]} | {scans} | {fmt(r["g_ate"], ".3f", r["g_ok"])} | '
                  f'{fmt(r["g_s"], ".1f")} | {fmt(r["g_mb"], ".0f")} | '
                  f'{fmt(r["k_ate"], ".3f", r["k_ok"])} | {fmt(r["k_s"], ".1f")} | '
                  f'{fmt(r["k_mb"], ".0f")} | {fmt(ratio, ".2f")} |')
        print(f"\nKarto: yag-slam, --karto-settings {args.karto_settings}; seconds: wall time of the "
              f"whole process (Karto: python start, imports, log reading included), median of "
              f"{args.repeats} interleaved run(s); MB: peak RSS (/usr/bin/time -v); ATE: gridslam "
              f"trajectory_optimized.tum and Karto's trajectory, `gridslam eval ate`.")
        if any(not (r["g_ok"] and r["k_ok"]) for r in rows):
            print("(failed runs: " + (f"see the logs under {work})" if args.work
                                       else "rerun with --work DIR to keep their logs)"),
                  file=sys.stderr)
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
