#!/usr/bin/env bash
# Builds the seed corpora fuzz/corpus/<target>/ from the shared real files
# (../shared/datasets, or $GRIDSLAM_DATA). Nothing here is committed: the corpora are rebuilt
# from the data on every run (small slices, so each seed is at most a few tens of kB).
# Needs bash, coreutils, gzip, bzip2 and python3 (standard library only).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
data="${GRIDSLAM_DATA:-$here/../../shared/datasets}"
if [ ! -d "$data/carmen" ]; then
    echo "seed.sh: no shared datasets at $data (set GRIDSLAM_DATA)" >&2
    exit 1
fi
corpus="$here/corpus"
for t in carmen g2o npy npz mat kitti_bin kitti_text tum_relations config; do
    mkdir -p "$corpus/$t"
done

# --- CARMEN: per log, the header and the first lines of each message type, plain and
# compressed (the reader picks bzip2/gzip by magic bytes).
c="$corpus/carmen"
i=0
for log in "$data"/carmen/radish_slamevaluation/*.clf.bz2 "$data"/carmen/corrected_stachniss/*.log.gz; do
    i=$((i + 1))
    case "$log" in
        *.bz2) cat_log() { bzcat "$log"; } ;;
        *) cat_log() { zcat "$log"; } ;;
    esac
    # `|| true`: head closes the pipe early (SIGPIPE under pipefail).
    { cat_log | head -n 12 || true; } >"$c/head$i.clf"
    for tag in ODOM FLASER ROBOTLASER1 PARAM NEFF; do
        { cat_log | grep -m 3 "^$tag " || true; } >"$c/$tag$i.clf"
        [ -s "$c/$tag$i.clf" ] || rm -f "$c/$tag$i.clf"
    done
    # A few consecutive interleaved lines from the middle of the log.
    { cat_log | sed -n '2000,2006p' || true; } >"$c/mid$i.clf"
    [ -s "$c/mid$i.clf" ] || rm -f "$c/mid$i.clf"
done
gzip -9 -c "$c/head1.clf" >"$c/head1.clf.gz"
bzip2 -9 -c "$c/mid1.clf" >"$c/mid1.clf.bz2"
gzip -9 -c "$c/mid2.clf" >"$c/mid2.clf.gz"

# --- g2o: the first lines of every benchmark graph (vertices), the first edges, and FIX.
g="$corpus/g2o"
for f in "$data"/posegraph/2d/*.g2o "$data"/posegraph/3d/*.g2o "$data"/posegraph/groundtruth/*.g2o; do
    b="$(basename "$f" .g2o)"
    grep -m 6 '^VERTEX' "$f" >"$g/$b.vertices.g2o" || true
    { grep -m 6 '^VERTEX' "$f" || true; grep -m 8 '^EDGE' "$f" || true; } >"$g/$b.g2o"
    grep -m 8 '^EDGE' "$f" >"$g/$b.edges.g2o" || true
done
{ grep -m 3 '^VERTEX' "$data/posegraph/2d/ring.g2o"; echo "FIX 0"; grep -m 3 '^EDGE' "$data/posegraph/2d/ring.g2o"; } >"$g/fix.g2o"

# --- TUM / relations: the first lines of aces.relations (same 8-column layout as TUM).
r="$corpus/tum_relations"
head -n 5 "$data/carmen/radish_slamevaluation/aces.relations" >"$r/aces.relations"
sed -n '1000,1003p' "$data/carmen/radish_slamevaluation/aces.relations" >"$r/aces_mid.relations"
# The ground-truth trajectories with 8 columns, if any (e.g. iSAM text files are not TUM).
for f in "$data"/posegraph/groundtruth/*.txt; do
    head -n 3 "$f" >"$r/$(basename "$f")"
done

# --- KITTI text: pose files, calib.txt, times.txt (first lines).
k="$corpus/kitti_text"
for f in "$data"/kitti/poses/*.txt; do
    head -n 3 "$f" >"$k/poses_$(basename "$f")"
done
for s in "$data"/kitti/sequences/*; do
    n="$(basename "$s")"
    cp "$s/calib.txt" "$k/calib_$n.txt"
    head -n 5 "$s/times.txt" >"$k/times_$n.txt"
done

# --- KITTI .bin: the first 64 points (1 kB) and a middle slice of each scan of sequence 00/01.
kb="$corpus/kitti_bin"
for s in "$data"/kitti/sequences/*; do
    n="$(basename "$s")"
    for f in "$s"/velodyne/00000[0-3].bin; do
        head -c 1024 "$f" >"$kb/${n}_$(basename "$f" .bin)_head.bin"
        tail -c 2048 "$f" >"$kb/${n}_$(basename "$f" .bin)_tail.bin"
    done
done

# --- npy / npz / MAT: small but valid slices of the real arrays (python, no numpy needed).
python3 - "$data" "$corpus" <<'PY'
import ast, io, os, struct, sys, zipfile, zlib

data, corpus = sys.argv[1], sys.argv[2]
ece = os.path.join(data, "ece276a")


def npy_parse(b):
    assert b[:6] == b"\x93NUMPY", "not npy"
    major = b[6]
    if major == 1:
        hlen = struct.unpack("<H", b[8:10])[0]
        start = 10
    else:
        hlen = struct.unpack("<I", b[8:12])[0]
        start = 12
    header = ast.literal_eval(b[start:start + hlen].decode("latin1"))
    return header, b[start + hlen:]


def npy_bytes(descr, fortran, shape, payload):
    shape_text = "()" if not shape else "(%s,)" % shape[0] if len(shape) == 1 else "(%s)" % ", ".join(map(str, shape))
    h = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, fortran, shape_text)
    pad = 64 - ((10 + len(h) + 1) % 64)
    h = h + " " * pad + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h.encode("latin1") + payload


def npy_slice(b, k):
    """The first k entries along the streaming axis (a contiguous prefix of the data)."""
    header, payload = npy_parse(b)
    shape = list(header["shape"])
    item = int(header["descr"][2:])
    if not shape:
        return b
    axis = len(shape) - 1 if header["fortran_order"] else 0
    shape[axis] = min(shape[axis], k)
    n = 1
    for d in shape:
        n *= d
    return npy_bytes(header["descr"], header["fortran_order"], shape, payload[: n * item])


def write_npz(path, arrays, method):
    with zipfile.ZipFile(path, "w", method) as z:
        for name, b in arrays:
            z.writestr(name + ".npy", b)


# npy: the ICP warm-up clouds (N, 3) and test_ranges (1081,), a few rows each.
npy_dir = os.path.join(corpus, "npy")
for obj in ("drill", "liq_container"):
    d = os.path.join(ece, "icp_warm_up", obj)
    for f in sorted(os.listdir(d)):
        if f.endswith(".npy"):
            b = open(os.path.join(d, f), "rb").read()
            open(os.path.join(npy_dir, "%s_%s" % (obj, f)), "wb").write(npy_slice(b, 16))
ranges = open(os.path.join(ece, "data", "test_ranges.npy"), "rb").read()
open(os.path.join(npy_dir, "test_ranges.npy"), "wb").write(ranges)
open(os.path.join(npy_dir, "test_ranges_16.npy"), "wb").write(npy_slice(ranges, 16))

# npz: every course archive with each array cut to 16 readings, stored and deflated.
npz_dir = os.path.join(corpus, "npz")
sources = []
for sub in ("data", "extra_wi2019", "third_party/weixiao-zhan_ECE276A_PR2"):
    d = os.path.join(ece, sub)
    sources += [os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".npz")]
for src in sources:
    with zipfile.ZipFile(src) as z:
        arrays = [(n[:-4], npy_slice(z.read(n), 16)) for n in z.namelist() if n.endswith(".npy")]
    base = os.path.basename(src)[:-4]
    write_npz(os.path.join(npz_dir, base + ".npz"), arrays, zipfile.ZIP_DEFLATED)
    write_npz(os.path.join(npz_dir, base + "_stored.npz"), arrays, zipfile.ZIP_STORED)
# A Hokuyo archive in the course layout (the shared data has none), its ranges taken from
# test_ranges.npy (1081 beams, one scan) and the scalars the course files carry.
_, r = npy_parse(ranges)
f8 = lambda x: npy_bytes("<f8", False, [], struct.pack("<d", x))
hokuyo = [
    ("angle_min", f8(-2.356194496154785)),
    ("angle_max", f8(2.356194496154785)),
    ("angle_increment", npy_bytes("<f8", False, [1, 1], struct.pack("<d", 0.004363323096185923))),
    ("range_min", f8(0.1)),
    ("range_max", npy_bytes("<i8", False, [], struct.pack("<q", 30))),
    ("ranges", npy_bytes("<f8", True, [1081, 1], r)),
    ("time_stamps", npy_bytes("<f8", False, [1], struct.pack("<d", 1544582648.7))),
]
write_npz(os.path.join(npz_dir, "Hokuyo_test_ranges.npz"), hokuyo, zipfile.ZIP_DEFLATED)
write_npz(os.path.join(npz_dir, "Hokuyo_test_ranges_stored.npz"), hokuyo, zipfile.ZIP_STORED)

# MAT: model.mat's header and its Mdata variable cut to 16 points, compressed and plain.
mat_dir = os.path.join(corpus, "mat")
for obj in ("drill", "liq_container"):
    b = open(os.path.join(ece, "icp_warm_up", obj, "model.mat"), "rb").read()
    head, rest = b[:128], b[128:]
    typ, size = struct.unpack("<II", rest[:8])
    elem = zlib.decompress(rest[8:8 + size]) if typ == 15 else rest
    typ, size = struct.unpack("<II", elem[:8])
    assert typ == 14, "expected a miMATRIX"
    body, pos, subs = elem[8:8 + size], 0, []
    while pos < len(body):
        t, n = struct.unpack("<II", body[pos:pos + 8])
        if t >> 16:  # small data element: n bytes packed into the tag
            subs.append((t & 0xFFFF, body[pos + 4:pos + 4 + (t >> 16)]))
            pos += 8
        else:
            subs.append((t, body[pos + 8:pos + 8 + n]))
            pos += 8 + n + (-n % 8)
    flags, dims, name, real = subs[0], subs[1], subs[2], subs[3]
    rows = struct.unpack("<i", dims[1][:4])[0]
    m = 16
    dims = (dims[0], struct.pack("<ii", rows, m))
    real = (real[0], real[1][: rows * m * 8])

    def element(t, payload):
        return struct.pack("<II", t, len(payload)) + payload + b"\0" * (-len(payload) % 8)

    matrix = element(14, b"".join(element(t, p) for t, p in (flags, dims, name, real)))
    open(os.path.join(mat_dir, obj + "_plain.mat"), "wb").write(head + matrix)
    z = zlib.compress(matrix, 9)
    open(os.path.join(mat_dir, obj + ".mat"), "wb").write(head + struct.pack("<II", 15, len(z)) + z)
PY

# --- config: the printed defaults (needs the built CLI) if present, and small overrides.
cf="$corpus/config"
printf '[mapping]\nresolution_m = 0.1\n' >"$cf/mapping.toml"
printf '[matching.voxels]\nmap_voxel_m = 0.05\nscan_voxel_m = 0.1\n\n[matching.icp]\nmax_iterations = 30\n' >"$cf/matching.toml"
printf '[dataset]\ncarmen_scan_source = "flaser"\ncarmen_max_range_m = 50.0\n' >"$cf/dataset.toml"
printf '[loop_closure.optimizer]\n' >"$cf/optimizer.toml"
bin="$here/../target/release/gridslam"
if [ -x "$bin" ]; then
    "$bin" config >"$cf/defaults.toml"
fi

for t in carmen g2o npy npz mat kitti_bin kitti_text tum_relations config; do
    printf '%-14s %4d seeds, %7d bytes\n' "$t" "$(ls "$corpus/$t" | wc -l)" "$(cat "$corpus/$t"/* | wc -c)"
done
