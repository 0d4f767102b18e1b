#!/usr/bin/env python3
"""Reads a gridslam rerun recording (`--rerun FILE.rrd`) back with rerun itself and prints what
it holds: the recording, each entity path (rows, static or temporal, archetypes), and each
timeline's range (durations in seconds, sequences as integers).

Needs the Python SDK of the same version as the `rerun` crate gridslam was built with (see
Cargo.toml):  pip install rerun-sdk==0.36.3
It uses rerun's own reader (`rerun.experimental.RrdReader`): rerun 0.36 has no
`rerun.dataframe`, and its catalog API needs a server plus the datafusion extra.

Usage: scripts/inspect_rrd.py FILE.rrd [--json]
Exit status 1 with a one-line message when the file cannot be read.
"""

import argparse
import json
import sys


def timeline_range(values):
    """(min, max) of a pyarrow time column as plain numbers: seconds for durations and
    timestamps, integers for sequences."""
    import pyarrow as pa
    import pyarrow.compute as pc

    is_time = pa.types.is_duration(values.type) or pa.types.is_timestamp(values.type)
    mm = pc.min_max(values.cast(pa.int64()) if is_time else values)
    lo, hi = mm["min"].as_py(), mm["max"].as_py()
    if lo is None:
        return None
    if is_time:
        scale = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[values.type.unit]
        return lo * scale, hi * scale
    return lo, hi


def inspect(path):
    import rerun as rr
    from rerun.experimental import RrdReader

    reader = RrdReader(path)
    recordings = reader.recordings()
    if not recordings:
        raise ValueError("no recording in the file")
    store = recordings[0]
    entities = {}
    timelines = {}
    chunks = 0
    for chunk in reader.stream(store=store).to_chunks():
        chunks += 1
        path_ = chunk.entity_path
        e = entities.setdefault(path_, {"static_rows": 0, "temporal_rows": 0, "archetypes": set()})
        e["static_rows" if chunk.is_static else "temporal_rows"] += chunk.num_rows
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                e["archetypes"].add(name.split(":")[0])
        for name in chunk.timeline_names:
            r = timeline_range(batch.column(name))
            if r is None:
                continue
            lo, hi = timelines.get(name, r)
            timelines[name] = (min(lo, r[0]), max(hi, r[1]))
    return {
        "rerun_sdk": rr.__version__,
        "recording": {
            "application_id": store.application_id,
            "recording_id": store.recording_id,
            "recordings_in_file": len(recordings),
        },
        "chunks": chunks,
        "entities": {
            p: {**v, "archetypes": sorted(v["archetypes"])} for p, v in sorted(entities.items())
        },
        "timelines": {k: {"min": v[0], "max": v[1]} for k, v in sorted(timelines.items())},
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rrd", help="a .rrd file")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    try:
        info = inspect(args.rrd)
    except ImportError as e:
        sys.exit(f"{args.rrd}: {e} (pip install rerun-sdk==0.36.3)")
    except Exception as e:  # noqa: BLE001 - any reader failure is a one-line error
        sys.exit(f"{args.rrd}: {' '.join(str(e).split())}")
    if args.json:
        print(json.dumps(info, indent=2))
        return
    rec = info["recording"]
    print(
        f"{args.rrd}: rerun-sdk {info['rerun_sdk']}, application {rec['application_id']}, "
        f"{info['chunks']} chunks"
    )
    print("entities:")
    for p, e in info["entities"].items():
        kind = []
        if e["static_rows"]:
            kind.append(f"{e['static_rows']} static")
        if e["temporal_rows"]:
            kind.append(f"{e['temporal_rows']} temporal")
        print(f"  {p:<40} {', '.join(kind):<22} {' '.join(e['archetypes'])}")
    print("timelines:")
    for name, r in info["timelines"].items():
        lo, hi = r["min"], r["max"]
        if isinstance(lo, float):
            print(f"  {name:<12} {lo:.3f} .. {hi:.3f} s")
        else:
            print(f"  {name:<12} {lo} .. {hi}")


if __name__ == "__main__":
    main()
