#!/usr/bin/python3
"""Writes the small hand-made hostile seeds committed in tests/fuzz/corpus/.

Each file is one bad input from docs/RELIABILITY.md ("Fuzzing"): truncated
data, wrong or zero or huge dimensions, decompression bombs, NaN/Inf
coordinates, all-empty frames, over-long / non-UTF-8 / SQL-looking names.
They seed the fuzzers and are replayed by the fuzz_*_regressions CTest tests;
every one must be rejected (or accepted) without a crash.

    /usr/bin/python3 tests/fuzz/make_hostile_seeds.py [OUT_DIR]

Parameter prefixes follow the comment at the top of each fuzz_*.cc.
"""
import os
import struct
import subprocess
import sys
import tempfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
OUT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "corpus")


def write(fuzzer, name, data):
    d = os.path.join(OUT, fuzzer)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def prefix(codec, w, h):
    return struct.pack("<BHH", codec, w, h)


def zstd_bomb(content_size):
    """A valid zstd frame header declaring content_size bytes, one empty raw
    block: costs nothing to send, would cost content_size to inflate."""
    fhd = 0xE0  # 8-byte frame content size, single segment, no checksum
    return (struct.pack("<IB", 0xFD2FB528, fhd) +
            struct.pack("<Q", content_size) + b"\x01\x00\x00")


def rvl_header(w, h, flags=0):
    return b"MRVL" + bytes([1, flags, 0, 0]) + struct.pack("<II", w, h)


# RVL stream for an all-zero 4x4 image: run of 16 zeros, 0 values.
# 16 -> nibbles 0x8 (0 | more), 0x2; 0 -> nibble 0x0; padded to one word.
RVL_ZERO_4x4 = struct.pack("<I", 0x82000000)


def rvl_stream(values):
    """RVL word stream (codec.cc RvlEncode), for small valid frames."""
    words, word, nibbles = [], 0, 0

    def put(v):
        nonlocal word, nibbles
        while True:
            nib = v & 7
            v >>= 3
            if v:
                nib |= 8
            word = ((word << 4) | nib) & 0xFFFFFFFF
            nibbles += 1
            if nibbles == 8:
                words.append(word)
                word, nibbles = 0, 0
            if not v:
                break

    i, prev = 0, 0
    while i < len(values):
        z = 0
        while i < len(values) and values[i] == 0:
            i, z = i + 1, z + 1
        put(z)
        nz = 0
        while i + nz < len(values) and values[i + nz] != 0:
            nz += 1
        put(nz)
        for _ in range(nz):
            d = values[i] - prev
            put(((d << 1) ^ (d >> 31)) & 0xFFFFFFFF)
            prev = values[i]
            i += 1
    if nibbles:
        words.append((word << (4 * (8 - nibbles))) & 0xFFFFFFFF)
    return b"".join(struct.pack("<I", w) for w in words)


# A 4x4 frame 1 m away, with one hole.
RVL_1M_4x4 = rvl_stream([1000] * 5 + [0] + [1000] * 10)


def png_chunk(kind, body):
    return (struct.pack(">I", len(body)) + kind + body +
            struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))


def png(w, h, rows=None):
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr)
    if rows is not None:
        data += png_chunk(b"IDAT", zlib.compress(rows))
    return data + png_chunk(b"IEND", b"")


def depth_seeds():
    f = "fuzz_wire_depth"
    write(f, "rvl_truncated_header", prefix(0, 4, 4) + b"MRVL\x01")
    write(f, "rvl_zero_dims", prefix(0, 0, 0) + rvl_header(0, 0))
    write(f, "rvl_wrong_dims", prefix(0, 4, 4) + rvl_header(8, 2) + RVL_ZERO_4x4)
    write(f, "rvl_huge_dims", prefix(0, 640, 480) +
          rvl_header(0xFFFFFFFF, 0xFFFFFFFF))
    write(f, "rvl_all_zero_4x4_ok", prefix(0, 4, 4) + rvl_header(4, 4) +
          RVL_ZERO_4x4)
    write(f, "rvl_trailing_word", prefix(0, 4, 4) + rvl_header(4, 4) +
          RVL_ZERO_4x4 + b"\0\0\0\0")
    write(f, "rvl_zstd_bomb_4GiB", prefix(0, 640, 480) +
          rvl_header(640, 480, 1) + zstd_bomb(1 << 32))
    write(f, "zstd_bomb_1TiB", prefix(1, 640, 480) + zstd_bomb(1 << 40))
    write(f, "zstd_wrong_size", prefix(1, 4, 4) + zstd_bomb(31))


def color_seeds():
    f = "fuzz_wire_color"
    write(f, "none_with_bytes", prefix(0, 4, 4) + b"x")
    write(f, "png_huge_ihdr", prefix(2, 640, 480) + png(1 << 20, 1 << 20))
    write(f, "png_wrong_dims", prefix(2, 4, 4) + png(2, 2, b"\0" * 14))
    write(f, "png_truncated", prefix(2, 2, 2) + png(2, 2, b"\0" * 14)[:-20])
    write(f, "png_2x2_ok", prefix(2, 2, 2) + png(2, 2, (b"\0" + b"\x80" * 6) * 2))
    write(f, "jpeg_soi_eoi_only", prefix(1, 4, 4) + b"\xff\xd8\xff\xd9")
    write(f, "zstd_bomb_1TiB", prefix(3, 640, 480) + zstd_bomb(1 << 40))


def cluster_seeds():
    f = "fuzz_wire_cluster"
    head = lambda n, q, flags=0: (b"MCLU" + bytes([1, flags, 0, 0]) +
                                  struct.pack("<If", n, q))
    pre = lambda n, q: struct.pack("<If", n, q)
    write(f, "truncated", pre(10, 0.001) + head(10, 0.001)[:10])
    write(f, "count_mismatch", pre(10, 0.001) + head(11, 0.001) + zstd_bomb(33))
    write(f, "quantum_nan", pre(1, float("nan")) + head(1, float("nan")))
    write(f, "quantum_zero", pre(1, 0.0) + head(1, 0.0))
    write(f, "over_limit_5M", pre(5_000_000, 0.001) + head(5_000_000, 0.001) +
          zstd_bomb(15 * 5_000_000))
    write(f, "zstd_bomb", pre(100_000, 0.001) + head(100_000, 0.001, 1) +
          zstd_bomb(1 << 40))


def pcd(fields, w, h, data, body, sizes=None, types=None, points=None):
    n = len(fields.split())
    sizes = sizes or " ".join(["4"] * n)
    types = types or " ".join(["F"] * n)
    return ("# .PCD v0.7\nVERSION 0.7\nFIELDS %s\nSIZE %s\nTYPE %s\n"
            "COUNT %s\nWIDTH %d\nHEIGHT %d\nVIEWPOINT 0 0 0 1 0 0 0\n"
            "POINTS %d\nDATA %s\n" %
            (fields, sizes, types, " ".join(["1"] * n), w, h,
             w * h if points is None else points, data)).encode() + body


def pcd_seeds():
    f = "fuzz_cli_pcd"
    write(f, "empty.pcd", b"")
    write(f, "header_only_no_fields.pcd", "VERSION 0.7\nWIDTH 1\nDATA ascii\n")
    write(f, "points_1e9_ascii.pcd", pcd("x y z", 1000000000, 1, "ascii",
                                         b"0 0 0\n"))
    write(f, "points_mismatch.pcd", pcd("x y z", 3, 2, "ascii", b"0 0 1\n" * 6,
                                        points=7))
    write(f, "binary_truncated.pcd", pcd("x y z", 100, 1, "binary",
                                         struct.pack("<3f", 0, 0, 1)))
    write(f, "compressed_bomb.pcd", pcd("x y z", 1000000, 1,
                                        "binary_compressed",
                                        struct.pack("<II", 4, 12000000) +
                                        b"\0" * 4))
    write(f, "nan_inf_ascii.pcd", pcd("x y z", 4, 1, "ascii",
                                      b"nan nan nan\ninf -inf 1\n"
                                      b"0 0 1\n1e39 0 1\n"))
    write(f, "all_nan_organized.pcd", pcd("x y z", 4, 4, "ascii",
                                          b"nan nan nan\n" * 16))
    write(f, "no_xyz.pcd", pcd("a b", 2, 1, "ascii", b"1 2\n3 4\n"))
    write(f, "size_mismatch.pcd", pcd("x y z", 1, 1, "binary",
                                      struct.pack("<3f", 0, 0, 1),
                                      sizes="4 4"))


def ply(fmt, elements, body):
    head = "ply\nformat %s 1.0\n" % fmt
    for name, count, props in elements:
        head += "element %s %d\n" % (name, count)
        head += "".join("property %s\n" % p for p in props)
    return (head + "end_header\n").encode() + body


XYZ = ["float x", "float y", "float z"]


def ply_seeds():
    f = "fuzz_cli_ply"
    write(f, "empty.ply", b"")
    write(f, "no_end_header.ply", b"ply\nformat ascii 1.0\nelement vertex 1\n")
    write(f, "vertex_4e9.ply", ply("binary_little_endian",
                                   [("vertex", 4000000000, XYZ)], b"\0" * 12))
    write(f, "vertex_truncated.ply", ply("binary_little_endian",
                                         [("vertex", 1000, XYZ)], b"\0" * 12))
    write(f, "nan_inf_ascii.ply", ply("ascii", [("vertex", 3, XYZ)],
                                      b"nan nan nan\ninf 0 1\n0 0 1\n"))
    cam = ["float view_px", "float view_py", "float view_pz",
           "float x_axisx", "float x_axisy", "float x_axisz",
           "float y_axisx", "float y_axisy", "float y_axisz",
           "float z_axisx", "float z_axisy", "float z_axisz",
           "float focal", "float scalex", "float scaley",
           "float centerx", "float centery",
           "int viewportx", "int viewporty", "float k1", "float k2"]
    write(f, "camera_viewport_lies.ply",
          ply("ascii", [("vertex", 2, XYZ), ("camera", 1, cam)],
              b"0 0 1\n0 1 1\n" + b"0 " * 17 + b"64 48 0 0\n"))
    write(f, "face_list_huge.ply",
          ply("binary_little_endian",
              [("vertex", 1, XYZ), ("face", 1, ["list uchar int vertex_indices"])],
              struct.pack("<3f", 0, 0, 1) + b"\xff"))


def request_seeds():
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "grpc_tools.protoc",
                        "-I", os.path.join(ROOT, "proto"), "--python_out=" + tmp,
                        os.path.join(ROOT, "proto", "mugshot.proto")],
                       check=True)
        sys.path.insert(0, tmp)
        import mugshot_pb2 as pb  # noqa: E402  (generated above)

    f = "fuzz_server_request"

    def frame(cloud, w=4, h=4, depth=None, unit=0.001, fx=525.0):
        fr = cloud.frame
        fr.width, fr.height, fr.fx, fr.fy, fr.cx, fr.cy = w, h, fx, 525.0, 2, 2
        fr.depth_unit_m = unit
        fr.depth_encoding = pb.DEPTH_ENCODING_RVL
        fr.color_encoding = pb.COLOR_ENCODING_NONE
        fr.depth = depth if depth is not None else rvl_header(w, h) + RVL_1M_4x4

    def cluster(cloud, n=10, q=0.001, plane=None, data=None):
        c = cloud.cluster
        c.point_count, c.quantum_m = n, q
        c.data = data if data is not None else (
            b"MCLU\x01\0\0\0" + struct.pack("<If", n, q) + zstd_bomb(1 << 40))
        if plane:
            c.plane.extend(plane)

    def add_view(name, tag_name, **kw):
        r = pb.AddViewRequest()
        r.object = name
        for k, v in kw.get("meta", {}).items():
            r.metadata[k] = v
        frame(r.cloud)
        write(f, tag_name, b"\x01" + r.SerializeToString())

    def classify(tag_name, build):
        r = pb.ClassifyRequest()
        build(r)
        write(f, tag_name, b"\x00" + r.SerializeToString())

    add_view("m" * 200, "add_view_name_200_bytes")
    add_view("x'); DROP TABLE views; --", "add_view_sql_name")
    add_view("tab\there", "add_view_control_char_name")
    add_view("milk", "add_view_33_metadata",
             meta={"k%d" % i: "v" for i in range(33)})
    # Non-UTF-8 bytes in a proto3 string: protobuf itself refuses the parse.
    raw = pb.AddViewRequest()
    raw.object = "AAAA"
    frame(raw.cloud)
    write(f, "add_view_non_utf8_name",
          b"\x01" + raw.SerializeToString().replace(b"AAAA", b"\xff\xfe\xc0\x80"))
    add_view("caf\u00e9 \u2615 \U0001F95B", "add_view_unicode_name_ok")
    classify("classify_frame_4x4_ok", lambda r: frame(r.cloud))
    classify("classify_all_zero_depth",
             lambda r: frame(r.cloud, depth=rvl_header(4, 4) + RVL_ZERO_4x4))
    classify("classify_huge_frame", lambda r: frame(r.cloud, 100000, 100000))
    classify("classify_zero_unit", lambda r: frame(r.cloud, unit=0.0))
    classify("classify_nan_fx", lambda r: frame(r.cloud, fx=float("nan")))
    classify("classify_cluster_bomb", lambda r: cluster(r.cloud))
    classify("classify_cluster_nan_plane",
             lambda r: cluster(r.cloud, plane=[float("nan"), 0, 1, 0]))
    classify("classify_cluster_zero_normal",
             lambda r: cluster(r.cloud, plane=[0, 0, 0, 1]))
    classify("classify_cluster_10M_points",
             lambda r: cluster(r.cloud, n=10_000_000))
    classify("classify_no_cloud", lambda r: r.options.SetInParent())
    classify("classify_bad_k", lambda r: (frame(r.cloud),
                                           setattr(r.options, "k", 1000)))
    write(f, "truncated_varint", b"\x00\x0a\xff\xff\xff")

def recipe(pattern, points=0, w=1, h=1, extent_log2=0, centre=(0.0, 0.0, 1.0),
           nonfinite=0, seed=1, stages=0, cancel_after=0, objects=0,
           organized=False, pinhole=False, colourless=False, threads=1,
           plane_mode=0, plane=(0.0, 0.0, 0.0, 0.0)):
    """A cloud recipe for fuzz_core_degenerate (layout: the comment at the
    top of fuzz_core_degenerate.cc)."""
    flags = (organized | pinhole << 1 | colourless << 2 | (threads == 2) << 3 |
             plane_mode << 4)
    return (struct.pack("<BBIHHB", pattern, flags, points, w - 1, h - 1,
                        extent_log2 + 32) +
            struct.pack("<3fBIBHB", *centre, nonfinite, seed, stages,
                        cancel_after, objects) +
            struct.pack("<4f", *plane))


def core_seeds():
    f = "fuzz_core_degenerate"
    coincident, collinear, sheet, box, scene = range(5)
    table = (0.0, 0.1, 1.0)
    write(f, "empty", b"")
    write(f, "coincident_200k", recipe(coincident, 200_000,
                                       centre=(0.1, 0.1, 1.0)))
    write(f, "collinear_200k_12cm", recipe(collinear, 200_000, extent_log2=-3,
                                           centre=(0.1, 0.1, 1.0)))
    write(f, "collinear_200k_1um", recipe(collinear, 200_000, extent_log2=-20,
                                          centre=(0.1, 0.1, 1.0)))
    write(f, "one_voxel_200k", recipe(box, 200_000, extent_log2=-10,
                                      centre=(0.1, 0.1, 1.0)))
    write(f, "sheet_200k", recipe(sheet, 200_000, extent_log2=-1,
                                  centre=(0.0, 0.0, 1.2)))
    # Random clouds cost the most per point (a minute at the bound under
    # ASan); the committed ones stay small so that a fuzzing run's time goes
    # to mutations and the replay test stays quick.
    write(f, "random_box_20k", recipe(box, 20_000, centre=(0.0, 0.0, 1.5)))
    write(f, "plane_two_boxes_ok", recipe(scene, 60_000, extent_log2=-2,
                                          centre=table, objects=2,
                                          plane_mode=1))
    write(f, "plane_five_boxes_two_threads",
          recipe(scene, 150_000, extent_log2=-1, centre=table, objects=5,
                 threads=2, plane_mode=1))
    write(f, "nan_inf_half", recipe(box, 50_000, extent_log2=-2,
                                    centre=table, nonfinite=128))
    write(f, "all_nonfinite", recipe(coincident, 1000, nonfinite=255))
    write(f, "qqvga_random_depth", recipe(box, w=160, h=120,
                                         centre=(0, 0, 0.5), organized=True,
                                         pinhole=True))
    write(f, "vga_wall", recipe(coincident, w=640, h=480, organized=True,
                                pinhole=True, colourless=True))
    write(f, "vga_scene_ok", recipe(scene, w=640, h=480, extent_log2=-1,
                                    centre=table, objects=2, organized=True,
                                    pinhole=True))
    write(f, "vga_coincident_not_pinhole",
          recipe(coincident, w=640, h=480, organized=True))
    write(f, "scene_cancelled_at_first_poll",
          recipe(scene, 60_000, extent_log2=-2, centre=table, objects=2,
                 cancel_after=1))
    write(f, "huge_coordinates", recipe(box, 20_000, extent_log2=15,
                                        centre=(2e8, -2e8, 2e8)))
    write(f, "subnanometre_sheet_far", recipe(sheet, 20_000, extent_log2=-32,
                                              centre=(0.0, 0.0, 1e6)))
    write(f, "degenerate_given_plane",
          recipe(box, 5000, extent_log2=-3, plane_mode=2,
                 plane=(-1e34, 1e34, 0.0, 1.0)))


if __name__ == "__main__":
    depth_seeds()
    color_seeds()
    cluster_seeds()
    pcd_seeds()
    ply_seeds()
    request_seeds()
    core_seeds()
    total = sum(os.path.getsize(os.path.join(d, x))
                for d, _, files in os.walk(OUT) for x in files)
    print("hostile seeds written to %s: %d bytes" % (OUT, total))
