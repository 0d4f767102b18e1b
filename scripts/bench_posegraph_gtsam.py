#!/usr/bin/env python3
"""Side-by-side timing: `gridslam posegraph --json` (release binary) vs gtsam's Gauss-Newton.

Benchmark, not a test. For each g2o file, runs both REPEAT times alternately on the same
machine and prints the min and median optimisation wall time of each and their ratios
ours / gtsam.

gtsam side (as in shared/datasets/posegraph/README.md): gtsam.readG2o(file, is3D), a prior on
pose 0 at its initial value (2D sigmas 1e-2, 1e-2, 1e-3; 3D 1e-3 rot, 1e-2 trans) fixes the
gauge, GaussNewtonOptimizer with default parameters (relative and absolute error decrease
tolerances 1e-5, COLAMD, multifrontal Cholesky); time = optimize() only (file reading
excluded). Our side: `optimize_seconds` from --json (also excludes file reading; includes
validation, the symbolic analysis and, with --init chordal, the initialisation).

Both start from the same guess: with `-- --init chordal` gtsam starts from its own chordal
initialisation too (3D: InitializePose3.initialize; 2D: lago.initialize, gtsam's nearest
equivalent) and its time includes that initialisation, as ours does (--gtsam-init overrides).

Usage: scripts/bench_posegraph_gtsam.py [--binary target/release/gridslam] [--repeat 3]
       [--gtsam-init auto|file|chordal] [--data DIR] [FILES relative to DIR ...]
       [-- extra gridslam flags]
Skips gtsam with a message when it is not installed.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

DEFAULT_FILES = ["2d/city10000.g2o", "3d/sphere2500.g2o"]


def run_ours(binary, path, extra):
    out = subprocess.run(
        [binary, "posegraph", path, "--json", *extra], capture_output=True, text=True
    )
    if out.returncode != 0:
        sys.exit(f"gridslam failed on {path}: {out.stderr.strip()}")
    return json.loads(out.stdout)


def run_gtsam(gtsam, path, init="file"):
    is3d = "SE3" in open(path).read(4096)
    graph, initial = gtsam.readG2o(path, is3d)
    if is3d:
        noise = gtsam.noiseModel.Diagonal.Sigmas([1e-3] * 3 + [1e-2] * 3)
        graph.add(gtsam.PriorFactorPose3(0, initial.atPose3(0), noise))
    else:
        noise = gtsam.noiseModel.Diagonal.Sigmas([1e-2, 1e-2, 1e-3])
        graph.add(gtsam.PriorFactorPose2(0, initial.atPose2(0), noise))
    init_seconds = 0.0
    if init == "chordal":
        start = time.perf_counter()
        if is3d:
            initial = gtsam.InitializePose3.initialize(graph)
        else:
            initial = gtsam.lago.initialize(graph)
        init_seconds = time.perf_counter() - start
    params = gtsam.GaussNewtonParams()
    optimizer = gtsam.GaussNewtonOptimizer(graph, initial, params)
    start = time.perf_counter()
    result = optimizer.optimize()
    seconds = time.perf_counter() - start + init_seconds
    return {
        "seconds": seconds,
        "init_seconds": init_seconds,
        "iterations": optimizer.iterations(),
        "error": graph.error(result),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = os.path.dirname(os.path.abspath(__file__))
    crate = os.path.dirname(here)
    parser.add_argument("--binary", default=os.path.join(crate, "target/release/gridslam"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--gtsam-init", choices=["auto", "file", "chordal"], default="auto")
    parser.add_argument(
        "--data",
        default=os.path.join(
            os.environ.get("GRIDSLAM_DATA", os.path.join(crate, "../shared/datasets")),
            "posegraph",
        ),
    )
    parser.add_argument("files", nargs="*", default=DEFAULT_FILES)
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        cut = argv.index("--")
        argv, extra = argv[:cut], argv[cut + 1 :]
    args = parser.parse_args(argv)
    gtsam_init = args.gtsam_init
    if gtsam_init == "auto":
        ours_chordal = any(
            a == "--init=chordal" or (a == "--init" and extra[k + 1 : k + 2] == ["chordal"])
            for k, a in enumerate(extra)
        )
        gtsam_init = "chordal" if ours_chordal else "file"

    try:
        import gtsam  # noqa: F401
    except ImportError:
        gtsam = None
        print("gtsam is not installed (pip install gtsam): timing gridslam only")

    print(f"gtsam init: {gtsam_init}; times in s, min / median over {args.repeat} runs")
    print(f"{'file':22} {'ours min/med':>13} {'it':>2} {'fac':>3} {'gtsam min/med':>13} {'it':>2}"
          f" {'ratio min/med':>13}  ours chi2 / F")
    for rel in args.files:
        path = os.path.join(args.data, rel)
        ours, theirs, last, last_g = [], [], None, None
        for _ in range(args.repeat):
            last = run_ours(args.binary, path, extra)
            ours.append(last["optimize_seconds"])
            if gtsam is not None:
                last_g = run_gtsam(gtsam, path, gtsam_init)
                theirs.append(last_g["seconds"])
        o_min, o_med = min(ours), statistics.median(ours)
        line = (f"{rel:22} {o_min:6.3f}/{o_med:6.3f} {last['iterations']:2d}"
                f" {last.get('factorizations', last['iterations']):3d}")
        if theirs:
            g_min, g_med = min(theirs), statistics.median(theirs)
            line += (f" {g_min:6.3f}/{g_med:6.3f} {last_g['iterations']:2d}"
                     f" {o_min / g_min:6.2f}/{o_med / g_med:6.2f}")
        else:
            line += f" {'-':>13} {'-':>2} {'-':>13}"
        line += f"  {last['chi2_final']:.6g} / {last['sesync_objective']:.6g}"
        print(line, flush=True)
        print(f"{'':22} runs ours {['%.3f' % s for s in ours]}"
              + (f" gtsam {['%.3f' % s for s in theirs]}" if theirs else ""), flush=True)


if __name__ == "__main__":
    main()
