#!/usr/bin/env python3
"""Splits a relations score (Kümmerle et al. 2009) by how well each relation's scans measure
the motion along the robot's heading, and compares three estimates of each short relation
along that heading: gridslam's optimised trajectory, the wheel odometry, and the reference.

usage: scripts/relations_by_corridor.py RUN_DIR RAW_LOG RELATIONS

RUN_DIR is a `gridslam run` output (trajectory_optimized.tum, trajectory_odometry.tum), RAW_LOG
the CARMEN log it ran on (FLASER lines, plain or .bz2/.gz), RELATIONS its `.relations` file.
Needs numpy only.

A scan's *forward information fraction* is the share of its surface normals' squared
components along the robot's x axis (normals from each reading's two beam neighbours, skipped
where they are over 0.5 m apart): near 0 in a corridor seen along its length, 0.5 in a round
room. A relation gets the smaller of its two scans' fractions.

Wheel odometry does not know whether the robot is in a corridor; scan matching does. An
estimate whose along-track error grows where the scans carry little along-track information
was derived from the scans.

A second table splits the short relations by how far the reference's translation lies from the
odometry's (|reference - odometry|, the odometry's relative translation in the relation's
frame): the ACES reference sits on a 5 cm lattice around the odometry (0, 5, 7.07 = 5·√2 and
10 cm to within a millimetre), and the table gives each group's mean translational error of
the odometry and of gridslam's optimised trajectory.
"""
import bz2
import gzip
import math
import sys

import numpy as np

SHORT_S = 2.0  # relations spanning less than this are compared along the track
BINS = [(0.0, 0.1), (0.1, 0.2), (0.2, 1.01)]
LATTICE_M = [0.0, 0.05, 0.05 * math.sqrt(2.0), 0.10]  # reference - odometry steps
LATTICE_TOLERANCE_M = 0.001


def open_text(path):
    if path.endswith(".bz2"):
        return bz2.open(path, "rt")
    if path.endswith(".gz"):
        return gzip.open(path, "rt")
    return open(path)


def beam_step_deg(n):
    """FLASER beam spacing, as gridslam's reader by default (`FlaserAngleStep::Auto`): 180° / n
    for 180 or 360 beams, else 180° / (n − 1); the first beam at −90°."""
    return 180.0 / n if n in (180, 360) or n <= 1 else 180.0 / (n - 1)


def forward_fractions(raw_log):
    """{ipc_timestamp rounded to 0.1 ms: forward information fraction} per FLASER scan."""
    fractions = {}
    for line in open_text(raw_log):
        if not line.startswith("FLASER"):
            continue
        f = line.split()
        n = int(f[1])
        ranges = np.array(list(map(float, f[2 : 2 + n])))
        stamp = float(f[2 + n + 6])
        angles = np.radians(np.arange(n) * beam_step_deg(n) - 90.0)
        valid = (ranges > 0.05) & (ranges < 40.0)
        points = np.c_[ranges * np.cos(angles), ranges * np.sin(angles)]
        chord = points[2:] - points[:-2]
        length = np.hypot(chord[:, 0], chord[:, 1])
        ok = valid[:-2] & valid[1:-1] & valid[2:] & (length > 1e-6) & (length <= 0.5)
        # The normal is the chord turned by 90°: its x component is the chord's y component.
        nx = chord[ok, 1] / length[ok]
        fractions[round(stamp, 4)] = float(np.mean(nx**2)) if ok.any() else math.nan
    return fractions


def read_tum(path):
    poses = {}
    for row in np.loadtxt(path, ndmin=2):
        t, x, y, qz, qw = row[0], row[1], row[2], row[6], row[7]
        poses[round(t, 4)] = (x, y, 2.0 * math.atan2(qz, qw))
    return poses


def relative_xy(poses, t1, t2):
    (x1, y1, a1), (x2, y2, _) = poses[round(t1, 4)], poses[round(t2, 4)]
    c, s = math.cos(a1), math.sin(a1)
    dx, dy = x2 - x1, y2 - y1
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def lattice_table(r):
    """Short relations grouped by |reference − odometry| (columns: see main's rows)."""
    short = r[:, 1] < SHORT_S
    step = r[:, 7]
    groups = [(f"{m * 100:.2f} cm", np.abs(step - m) < LATTICE_TOLERANCE_M) for m in LATTICE_M]
    on_lattice = np.any([g for _, g in groups], axis=0)
    groups.append(("other", ~on_lattice))
    print()
    print("| reference - odometry | short relations | odometry's error m | ours m |")
    print("|---|---:|---:|---:|")
    for name, g in groups:
        s = short & g
        print(f"| {name} | {s.sum()} | {r[s, 7].mean():.4f} | {r[s, 6].mean():.4f} |")
    for name, s in (("short", short), ("long", ~short)):
        print(f"{name} relations ({s.sum()}): odometry {r[s, 7].mean():.4f} m, "
              f"ours {r[s, 6].mean():.4f} m")


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__.split("\n\n")[1])
    run_dir, raw_log, relations = sys.argv[1:]
    optimised = read_tum(f"{run_dir}/trajectory_optimized.tum")
    odometry = read_tum(f"{run_dir}/trajectory_odometry.tum")
    fractions = forward_fractions(raw_log)
    rows = []
    for line in open(relations):
        if not line.strip() or line.startswith("#"):
            continue
        f = list(map(float, line.split()))
        t1, t2, reference = f[0], f[1], np.array(f[2:4])
        if round(t1, 4) not in optimised or round(t2, 4) not in optimised:
            continue
        ours, odo = relative_xy(optimised, t1, t2), relative_xy(odometry, t1, t2)
        # The relations metric's translational error (Kümmerle et al. 2009) is this norm
        # expressed in the reference relation's end frame; a rotation keeps the norm.
        ours_error = float(np.linalg.norm(ours - reference))
        odo_error = float(np.linalg.norm(odo - reference))
        length = np.linalg.norm(reference)
        along = reference / length if length > 1e-3 else np.array([1.0, 0.0])
        fraction = min(fractions[round(t1, 4)], fractions[round(t2, 4)])
        rows.append(
            (
                fraction,
                t2 - t1,
                np.linalg.norm(ours - reference),
                abs((ours - odo) @ along),
                abs((ours - reference) @ along),
                abs((odo - reference) @ along),
                ours_error,
                odo_error,
            )
        )
    r = np.array(rows)
    print(f"{len(r)} relations, mean translational error {r[:, 2].mean():.4f} m")
    print("| forward information | relations | error m | short ones | along-track m: "
          "ours-odometry | ours-reference | odometry-reference |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for lo, hi in BINS:
        b = (r[:, 0] >= lo) & (r[:, 0] < hi)
        s = b & (r[:, 1] < SHORT_S)
        print(
            f"| {lo:.1f}-{min(hi, 1.0):.1f} | {b.sum()} | {r[b, 2].mean():.4f} | {s.sum()} | "
            f"{r[s, 3].mean():.4f} | {r[s, 4].mean():.4f} | {r[s, 5].mean():.4f} |"
        )
    lattice_table(r)


if __name__ == "__main__":
    main()
