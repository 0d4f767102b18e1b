#!/usr/bin/env python3
"""Per-log mean, min and max of the optimised ATE (and ACES relations) over several
scripts/bench_logs.sh tables of the same configuration (e.g. scripts/bench_perturbed.sh's).

A run whose row for a log repeats an earlier run's exactly is not a new sample of that log
(the perturbation did not reach it: min_translation_m changes nothing where scans are 0.5-1 m
apart) and is left out of its statistics.

Usage: scripts/aggregate_bench.py TABLE.md [TABLE.md ...]
"""
import statistics
import sys

RAW_LOGS = ("intel", "aces", "mit-csail")
BAR_M = 0.25  # issue #13: every simulated log within 0.25 m


def rows(path):
    """{log: cells} of one markdown table written by bench_logs.sh."""
    table = {}
    with open(path) as f:
        for line in f:
            if not line.startswith("| ") or line.startswith("| log"):
                continue
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            table[cells[0]] = cells
    return table


def number(cell):
    try:
        return float(cell)
    except ValueError:
        return None


def main(paths):
    if not paths:
        sys.exit(__doc__)
    tables = [rows(p) for p in paths]
    logs = list(tables[0])
    print("| log | runs | ATE optimised m: mean | min | max | ACES relations m: mean |")
    print("|---|---:|---:|---:|---:|---:|")
    sim_means = []
    for log in logs:
        samples, seen = [], set()
        for table in tables:
            cells = table.get(log)
            if cells is None:
                continue
            key = tuple(cells[3:6])
            if key in seen:
                continue
            seen.add(key)
            samples.append(cells)
        ate = [v for v in (number(c[4]) for c in samples) if v is not None]
        rel = [v for v in (number(c[5]) for c in samples) if v is not None]
        if not ate:
            print(f"| {log} | 0 | – | – | – | – |")
            continue
        mean = statistics.mean(ate)
        if log not in RAW_LOGS:
            sim_means.append(mean)
        rel_text = f"{statistics.mean(rel):.4f}" if rel else "–"
        print(f"| {log} | {len(ate)} | {mean:.3f} | {min(ate):.3f} | {max(ate):.3f} | {rel_text} |")
    if sim_means:
        within = sum(m <= BAR_M for m in sim_means)
        print(f"\nsimulations: mean of the per-log means {statistics.mean(sim_means):.3f} m; "
              f"{within} of {len(sim_means)} logs within {BAR_M} m on average")


if __name__ == "__main__":
    main(sys.argv[1:])
