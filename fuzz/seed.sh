#!/usr/bin/env bash
# Builds the seed corpora fuzz/corpus/<target>/ from the shared real files
# (../shared/datasets, or $GRIDSLAM_DATA). Nothing here is committed: the corpora are rebuilt
# from the data on every run (small slices, so each seed is at most a few tens of kB).
# Needs bash, coreutils, gzip, bzip2 and python3 (standard library only); the lz4 and zstd
# tools, when present, add compressed ROS bag seeds.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
data="${GRIDSLAM_DATA:-$here/../../shared/datasets}"
if [ ! -d "$data/carmen" ]; then
    echo "seed.sh: no shared datasets at $data (set GRIDSLAM_DATA)" >&2
    exit 1
fi
corpus="$here/corpus"
for t in carmen g2o npy npz mat kitti_bin kitti_text tum_relations config rosbag; do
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
# Three 100 kB blocks (`bzip2 -1`, about 35 kB): the reader decodes them on several threads.
{ bzcat "$data/carmen/radish_slamevaluation/aces.clf.bz2" | head -c 250000 || true; } | sed '$d' |
    bzip2 -1 -c >"$c/blocks3.clf.bz2"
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

# --- ROS bags: from the three real bags, the connections/schemas/channels and the first two
# messages of each topic, rewritten small: ROS 1 with none, bz2 and (with the lz4 tool) lz4
# chunks and unchunked; MCAP unchunked, in an uncompressed chunk and (with the zstd tool) a
# zstd chunk; a ROS 2 SQLite file with the same tables; and the raw messages (CDR and ROS 1)
# for the message decoders.
python3 - "$data" "$corpus" <<'PY'
import os, sqlite3, struct, subprocess, sys, bz2, shutil

data, corpus = sys.argv[1], sys.argv[2]
rb = os.path.join(data, "rosbag")
out_dir = os.path.join(corpus, "rosbag")
os.makedirs(out_dir, exist_ok=True)
PER_TOPIC = 2


def put(name, b):
    open(os.path.join(out_dir, name), "wb").write(b)


def lz4_frame_decode(src):
    """LZ4 frame format (what ROS 1 lz4 chunks hold), decoded in pure Python."""
    assert struct.unpack("<I", src[:4])[0] == 0x184D2204, "not an LZ4 frame"
    flg = src[4]
    i = 7 + (8 if flg & 0x08 else 0) + (4 if flg & 0x01 else 0)
    out = bytearray()
    while True:
        size = struct.unpack("<I", src[i:i + 4])[0]
        i += 4
        if size == 0:
            break
        raw, size = size & 0x80000000, size & 0x7FFFFFFF
        block = src[i:i + size]
        i += size + (4 if flg & 0x10 else 0)
        if raw:
            out += block
            continue
        j = 0
        while j < len(block):
            token = block[j]
            j += 1
            lit = token >> 4
            if lit == 15:
                while True:
                    b = block[j]
                    j += 1
                    lit += b
                    if b != 255:
                        break
            out += block[j:j + lit]
            j += lit
            if j >= len(block):
                break
            off = block[j] | (block[j + 1] << 8)
            j += 2
            ml = token & 15
            if ml == 15:
                while True:
                    b = block[j]
                    j += 1
                    ml += b
                    if b != 255:
                        break
            ml += 4
            start = len(out) - off
            for k in range(ml):
                out.append(out[start + k])
    return bytes(out)


# --- ROS 1: the connections and the first messages of each from Intel's first chunk.
def ros1_records(b, at):
    while at < len(b):
        hl = struct.unpack("<I", b[at:at + 4])[0]
        header = b[at + 4:at + 4 + hl]
        dl = struct.unpack("<I", b[at + 4 + hl:at + 8 + hl])[0]
        body = b[at + 8 + hl:at + 8 + hl + dl]
        fields, k = {}, 0
        while k < len(header):
            fl = struct.unpack("<I", header[k:k + 4])[0]
            f = header[k + 4:k + 4 + fl]
            name, _, value = f.partition(b"=")
            fields[name] = value
            k += 4 + fl
        yield fields, header, body
        at += 8 + hl + dl


def ros1_record(fields, body):
    h = b"".join(struct.pack("<I", len(n) + 1 + len(v)) + n + b"=" + v for n, v in fields)
    return struct.pack("<I", len(h)) + h + struct.pack("<I", len(body)) + body


bag = open(os.path.join(rb, "intel_ros1.bag"), "rb").read()
magic = b"#ROSBAG V2.0\n"
inner = []
for fields, header, body in ros1_records(bag, len(magic)):
    if fields.get(b"op") == b"\x05":
        comp = fields[b"compression"]
        chunk = lz4_frame_decode(body) if comp == b"lz4" else bz2.decompress(body) if comp == b"bz2" else body
        seen = {}
        for f2, h2, b2 in ros1_records(chunk, 0):
            op = f2.get(b"op")
            if op == b"\x07":
                inner.append(struct.pack("<I", len(h2)) + h2 + struct.pack("<I", len(b2)) + b2)
            elif op == b"\x02":
                conn = f2[b"conn"]
                if seen.get(conn, 0) < PER_TOPIC:
                    seen[conn] = seen.get(conn, 0) + 1
                    inner.append(struct.pack("<I", len(h2)) + h2 + struct.pack("<I", len(b2)) + b2)
                    put("ros1_msg_conn%d_%d.bin" % (struct.unpack("<I", conn)[0], seen[conn]), b2)
        break
records = b"".join(inner)


def ros1_bag(compression, payload):
    chunk = ros1_record([(b"op", b"\x05"), (b"compression", compression), (b"size", struct.pack("<I", len(records)))], payload)
    head_len = len(ros1_record([(b"op", b"\x03"), (b"index_pos", b"\0" * 8)], b""))
    index_pos = len(magic) + head_len + len(chunk)
    head = ros1_record([(b"op", b"\x03"), (b"index_pos", struct.pack("<Q", index_pos))], b"")
    return magic + head + chunk


put("intel_ros1_none.bag", ros1_bag(b"none", records))
put("intel_ros1_bz2.bag", ros1_bag(b"bz2", bz2.compress(records, 9)))
if shutil.which("lz4"):
    lz = subprocess.run(["lz4", "-9", "-c"], input=records, stdout=subprocess.PIPE, check=True).stdout
    put("intel_ros1_lz4.bag", ros1_bag(b"lz4", lz))
# Top-level (unchunked) connection and message records, as some writers leave them.
put("intel_ros1_flat.bag", magic + ros1_record([(b"op", b"\x03"), (b"index_pos", b"\0" * 8)], b"") + records)

# --- MCAP: the header, every schema and channel, and the first messages of each channel of
# ACES, unchunked, in one uncompressed chunk and (with the zstd tool) in one zstd chunk.
mc = open(os.path.join(rb, "aces_ros2_mcap", "aces_ros2_mcap.mcap"), "rb").read()
MAGIC = b"\x89MCAP0\r\n"


def mcap_records(b, pos, end):
    while pos < end:
        op = b[pos]
        n = struct.unpack("<Q", b[pos + 1:pos + 9])[0]
        yield op, b[pos + 9:pos + 9 + n]
        pos += 9 + n


def rec(op, body):
    return bytes([op]) + struct.pack("<Q", len(body)) + body


header, keep, counts = None, [], {}
for op, body in mcap_records(mc, len(MAGIC), len(mc) - len(MAGIC)):
    if op == 0x01:
        header = rec(op, body)
    elif op == 0x06:
        cl = struct.unpack("<I", body[28:32])[0]
        rl = struct.unpack("<Q", body[32 + cl:40 + cl])[0]
        chunk = body[40 + cl:40 + cl + rl]
        for op2, b2 in mcap_records(chunk, 0, len(chunk)):
            if op2 in (0x03, 0x04):
                keep.append(rec(op2, b2))
            elif op2 == 0x05:
                ch = struct.unpack("<H", b2[:2])[0]
                if counts.get(ch, 0) < PER_TOPIC:
                    counts[ch] = counts.get(ch, 0) + 1
                    keep.append(rec(op2, b2))
                    put("mcap_msg_ch%d_%d.cdr" % (ch, counts[ch]), b2[22:])
        if len(counts) >= 4 and min(counts.values()) >= PER_TOPIC:
            break
    elif op in (0x03, 0x04):
        keep.append(rec(op, body))
inner = b"".join(keep)


def mcap_file(data_records):
    footer = rec(0x02, struct.pack("<QQI", 0, 0, 0))
    return MAGIC + header + data_records + rec(0x0F, struct.pack("<I", 0)) + footer + MAGIC


def chunk(compression, payload):
    c = compression.encode()
    body = struct.pack("<QQQI", 0, 0, len(inner), 0) + struct.pack("<I", len(c)) + c
    return rec(0x06, body + struct.pack("<Q", len(payload)) + payload)


put("aces_flat.mcap", mcap_file(inner))
put("aces_chunk.mcap", mcap_file(chunk("", inner)))
if shutil.which("zstd"):
    z = subprocess.run(["zstd", "-19", "-c", "-q"], input=inner, stdout=subprocess.PIPE, check=True).stdout
    put("aces_zstd.mcap", mcap_file(chunk("zstd", z)))

# --- ROS 2 SQLite: the same schema as the ACES .db3 with its topics and first messages.
src = sqlite3.connect("file:%s?mode=ro" % os.path.join(rb, "aces_ros2_sqlite3", "aces_ros2_sqlite3.db3"), uri=True)
path = os.path.join(out_dir, "aces.db3")
if os.path.exists(path):
    os.remove(path)
dst = sqlite3.connect(path)
dst.execute("PRAGMA page_size = 512")
for (sql,) in src.execute("SELECT sql FROM sqlite_master WHERE sql IS NOT NULL AND type = 'table'"):
    dst.execute(sql)
tables = {n for (n,) in src.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
cols = [r[1] for r in src.execute("PRAGMA table_info(topics)")]
for row in src.execute("SELECT * FROM topics"):
    dst.execute("INSERT INTO topics VALUES (%s)" % ",".join("?" * len(row)), row)
for (tid,) in src.execute("SELECT id FROM topics"):
    for row in src.execute("SELECT * FROM messages WHERE topic_id = ? ORDER BY id LIMIT ?", (tid, PER_TOPIC)):
        dst.execute("INSERT INTO messages VALUES (%s)" % ",".join("?" * len(row)), row)
dst.commit()
dst.execute("VACUUM")
dst.close()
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

for t in carmen g2o npy npz mat kitti_bin kitti_text tum_relations config rosbag; do
    printf '%-14s %4d seeds, %7d bytes\n' "$t" "$(ls "$corpus/$t" | wc -l)" "$(cat "$corpus/$t"/* | wc -c)"
done
