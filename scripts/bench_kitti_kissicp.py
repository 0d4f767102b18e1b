#!/usr/bin/env python3
"""Side-by-side benchmark: gridslam's KITTI odometry vs kiss-icp on the same frames.

A benchmark, not a test. For each case (sequence, frames) it runs, interleaved and repeated:
  - kiss-icp through its Python API (KissICP.register_frame, default KITTI config, deskew off:
    the odometry scans are already motion compensated), scans read and vertically corrected by
    kiss-icp's own KITTIOdometryDataset *before* the timer starts;
  - `gridslam kitti SEQ --gt --frames A..B --json --out TMP`, whose `seconds_per_frame` times
    the same work (range crop, voxelisation, ICP, map update; file reading excluded).
Seconds per frame are the mean over all frames of a run, minimum over repeats (the machine is
shared, the minimum is the least disturbed run). Translation errors are computed here, with
the same code for both, from the poses each tool returned (gridslam's poses.txt is converted
back from cam0 to the Velodyne frame with Tr): per consecutive pair,
‖trans(inv(ΔT_gt) · ΔT_est)‖, averaged.

kiss-icp missing: the kiss-icp columns are skipped with a message (pip install "numpy<2.3" kiss-icp).

Usage: scripts/bench_kitti_kissicp.py [--data DIR] [--gridslam BIN] [--repeats N] [--json]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CRATE = os.path.dirname(HERE)
CASES = [("00", 10, 16), ("01", 0, 10)]  # frames A..B, B excluded


def read_calib_tr(path):
    for line in open(path):
        if line.startswith("Tr:"):
            tr = np.eye(4)
            tr[:3, :4] = np.array([float(v) for v in line.split()[1:]]).reshape(3, 4)
            return tr
    raise SystemExit(f"{path}: no Tr: line")


def read_kitti_poses(path):
    rows = np.loadtxt(path, ndmin=2)
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :4] = rows.reshape(-1, 3, 4)
    return poses


def mean_translation_error(gt, est):
    errors = []
    for i in range(len(gt) - 1):
        delta_gt = np.linalg.inv(gt[i]) @ gt[i + 1]
        delta_est = np.linalg.inv(est[i]) @ est[i + 1]
        errors.append(np.linalg.norm((np.linalg.inv(delta_gt) @ delta_est)[:3, 3]))
    return float(np.mean(errors)), errors


def run_gridslam(binary, data, seq, a, b):
    seq_dir = os.path.join(data, "sequences", seq)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        cmd = [binary, "kitti", seq_dir, "--gt", os.path.join(data, "poses", f"{seq}.txt"),
               "--frames", f"{a}..{b}", "--json", "--out", out]
        summary = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        tr = read_calib_tr(os.path.join(seq_dir, "calib.txt"))
        cam = read_kitti_poses(os.path.join(out, "poses.txt"))
        velo = np.linalg.inv(tr) @ cam @ tr
    return summary["seconds_per_frame"], velo, summary


class KissRunner:
    def __init__(self, data, seq, a, b):
        from kiss_icp.config import load_config
        from kiss_icp.datasets.kitti import KITTIOdometryDataset
        from kiss_icp.kiss_icp import KissICP

        self.dataset = KITTIOdometryDataset(data, seq)
        self.frames = [self.dataset[i] for i in range(a, b)]  # read + corrected, untimed
        self.gt = self.dataset.gt_poses[a:b]  # already Velodyne poses
        self.make = lambda: KissICP(self._config(load_config))

    @staticmethod
    def _config(load_config):
        config = load_config(None)
        config.data.deskew = False
        return config

    def run(self):
        odometry = self.make()
        seconds, poses = [], []
        for points, timestamps in self.frames:
            start = time.perf_counter()
            odometry.register_frame(points, timestamps)
            seconds.append(time.perf_counter() - start)
            poses.append(odometry.last_pose.copy())
        return float(np.mean(seconds)), np.array(poses)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", default=os.environ.get(
        "GRIDSLAM_DATA", os.path.join(CRATE, "..", "shared", "datasets")))
    parser.add_argument("--gridslam", default=os.path.join(CRATE, "target", "release", "gridslam"))
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    data = os.path.join(args.data, "kitti")
    if not os.path.isdir(data):
        raise SystemExit(f"{data}: missing, pass --data or set GRIDSLAM_DATA")
    if not os.path.exists(args.gridslam):
        raise SystemExit(f"{args.gridslam}: missing, run `cargo build --release` first")
    try:
        import kiss_icp  # noqa: F401
        have_kiss = True
    except ImportError:
        have_kiss = False
        print('kiss-icp is not installed: skipping it (pip install "numpy<2.3" kiss-icp)',
              file=sys.stderr)

    results = []
    for seq, a, b in CASES:
        gt = None
        kiss = KissRunner(data, seq, a, b) if have_kiss else None
        ours_s, kiss_s = [], []
        ours_poses = kiss_poses = None
        for _ in range(args.repeats):
            if kiss:
                s, kiss_poses = kiss.run()
                kiss_s.append(s)
            s, ours_poses, _ = run_gridslam(args.gridslam, data, seq, a, b)
            ours_s.append(s)
        tr = read_calib_tr(os.path.join(data, "sequences", seq, "calib.txt"))
        gt_cam = read_kitti_poses(os.path.join(data, "poses", f"{seq}.txt"))[a:b]
        gt = np.linalg.inv(tr) @ gt_cam @ tr
        row = {"sequence": seq, "frames": f"{a}..{b}",
               "ours_trans_err_m": mean_translation_error(gt, ours_poses)[0],
               "ours_seconds_per_frame": min(ours_s),
               "ours_seconds_per_frame_median": float(np.median(ours_s))}
        if kiss:
            row["kiss_trans_err_m"] = mean_translation_error(gt, kiss_poses)[0]
            row["kiss_seconds_per_frame"] = min(kiss_s)
            row["kiss_seconds_per_frame_median"] = float(np.median(kiss_s))
            row["speed_ratio"] = row["ours_seconds_per_frame"] / row["kiss_seconds_per_frame"]
            row["error_no_worse"] = row["ours_trans_err_m"] <= row["kiss_trans_err_m"]
            row["at_most_half_time"] = row["speed_ratio"] <= 0.5
        results.append(row)

    if args.json:
        print(json.dumps({"repeats": args.repeats, "cases": results}))
        return
    print(f"seconds per frame: minimum (median) over {args.repeats} interleaved runs")
    print(f"{'case':<12} {'ours err m':>10} {'kiss err m':>10} {'ours s/f':>17} {'kiss s/f':>17} "
          f"{'ratio':>6}")
    for r in results:
        kiss_err = f"{r['kiss_trans_err_m']:.4f}" if "kiss_trans_err_m" in r else "-"
        kiss_s = (f"{r['kiss_seconds_per_frame']:.4f} ({r['kiss_seconds_per_frame_median']:.4f})"
                  if "kiss_seconds_per_frame" in r else "-")
        ours_s = f"{r['ours_seconds_per_frame']:.4f} ({r['ours_seconds_per_frame_median']:.4f})"
        ratio = f"{r['speed_ratio']:.2f}" if "speed_ratio" in r else "-"
        print(f"{r['sequence'] + ' ' + r['frames']:<12} {r['ours_trans_err_m']:>10.4f} "
              f"{kiss_err:>10} {ours_s:>17} {kiss_s:>17} {ratio:>6}")


if __name__ == "__main__":
    main()
