#!/usr/bin/env python3
"""Writes docs/PERFORMANCE.md from one full run of run_all.sh, so that every
figure in it comes from the benchmark output and none is typed by hand.

  performance_doc.py RESULTS_DIR > docs/PERFORMANCE.md

RESULTS_DIR holds run_all.sh's knn_bench.json, wire_bench.json,
scene_bench.json, loadgen.json and meta.json (the machine and the load).
deploy/benchmark.sh runs both steps."""
import json
import os
import sys

from summarize import fmt, load

# (target, how it is read off the run, the bar, True when lower is better)
TARGETS = [
    ("Classify of a real VGA frame, server-side p50", "ms",
     lambda r: r["lg"].get("classify1.server_p50_ms"), 15.0, True),
    ("RecognizeScene vs the PCL tutorial pipeline, CPU (milk scene)", "x faster",
     lambda r: ratio(r["scene"], "pipeline/tutorial/milk_cartoon",
                     "pipeline/mugshot/milk_cartoon"), 8.0, False),
    ("8 concurrent clients, frames encoded once", "frames/s",
     lambda r: r["lg"].get("classify8c.frames_per_s"), 100.0, False),
    ("kNN top-10 at 100k views, chi2", "ms",
     lambda r: cpu(r["knn"], "knn/mugshot/chi2/100000"), 0.5, True),
    ("... its recall@10 against the exact scan", "",
     lambda r: counter(r["knn"], "knn/mugshot/chi2/100000", "recall@10"),
     0.99, False),
    ("Bulk AddViews, durable views/s", "views/s",
     lambda r: r["lg"].get("ingest_bulk.durable_views_per_s"), 200.0, False),
    ("VGA RGB-D frame on the wire (RVL + JPEG 90)", "bytes",
     lambda r: counter(r["wire"], "wire/frame/rvl+jpeg90", "bytes"),
     150000.0, True),
    ("... its encode + decode", "ms",
     lambda r: sum_counters(r["wire"], "wire/frame/rvl+jpeg90",
                            ("encode_ms", "decode_ms")), 5.0, True),
    ("Server memory per stored view at 100k views", "bytes",
     lambda r: r["lg"].get("cold.rss_bytes_per_view"), 4096.0, True),
    ("First start on 100k views, to SERVING", "s",
     lambda r: ms_to_s(r["lg"].get("cold.serving_ms")), 2.0, True),
    ("Restart on 100k prepared views, to SERVING", "s",
     lambda r: ms_to_s(r["lg"].get("restart.serving_ms")), 2.0, True),
]


def cpu(res, name):
    return res[name]["cpu_ms"] if name in res else None


def counter(res, name, key):
    return res[name]["counters"].get(key) if name in res else None


def sum_counters(res, name, keys):
    if name not in res:
        return None
    vals = [res[name]["counters"].get(k) for k in keys]
    return None if None in vals else sum(vals)


def ratio(res, base, ours):
    b, o = cpu(res, base), cpu(res, ours)
    return b / o if b and o else None


def ms_to_s(v):
    return None if v is None else v / 1000.0


def load_all(d):
    def opt(name):
        path = os.path.join(d, name)
        return load(path) if os.path.exists(path) else {}
    lg_path = os.path.join(d, "loadgen.json")
    meta_path = os.path.join(d, "meta.json")
    return {
        "knn": opt("knn_bench.json"),
        "wire": opt("wire_bench.json"),
        "scene": opt("scene_bench.json"),
        "lg": json.load(open(lg_path)) if os.path.exists(lg_path) else {},
        "meta": json.load(open(meta_path)) if os.path.exists(meta_path) else {},
    }


def knn_table(res):
    # knn/<implementation>/<metric>/<views>: each mugshot row beside the
    # FLANN linear search of the same metric and size.
    rows = []
    for name, r in res.items():
        parts = name.split("/")
        if len(parts) != 4 or parts[0] != "knn" or parts[1] == "flann_linear":
            continue
        base = res.get(f"knn/flann_linear/{parts[2]}/{parts[3]}")
        rows.append((int(parts[3]), parts[2], parts[1], r, base))
    out = ["| views | metric | index | ms (CPU) | recall@10 | FLANN linear ms | faster |",
           "|---:|---|---|---:|---:|---:|---:|"]
    for n, metric, impl, r, base in sorted(rows, key=lambda x: x[:3]):
        rec = r["counters"].get("recall@10")
        out.append("| {} | {} | {} | {} | {} | {} | {} |".format(
            f"{n:,}", metric, impl, fmt(r["cpu_ms"]),
            "" if rec is None else f"{rec:.4f}",
            fmt(base["cpu_ms"]) if base else "",
            f"{base['cpu_ms'] / r['cpu_ms']:.1f}x" if base and r["cpu_ms"] else ""))
    extra = [(n, r) for n, r in res.items() if n.startswith("model/")]
    if extra:
        out += ["", "| model set | ms (CPU) | ms (wall) |", "|---|---:|---:|"]
        out += [f"| {n} | {fmt(r['cpu_ms'])} | {fmt(r['real_ms'])} |"
                for n, r in extra]
    return out


def wire_table(res):
    out = ["| case | bytes | encode ms | decode ms |", "|---|---:|---:|---:|"]
    for name, r in res.items():
        c = r["counters"]
        out.append("| {} | {} | {} | {} |".format(
            name.replace("wire/", ""), f"{int(c.get('bytes', 0)):,}",
            fmt(c.get("encode_ms", 0)), fmt(c.get("decode_ms", 0))))
    return out


def scene_table(res):
    pairs = []
    for name in res:
        parts = name.split("/")
        if len(parts) >= 3 and parts[1] == "mugshot":
            base = {"desc/mugshot/all_stages": "desc/tutorial/normals_r3cm+vfh"}.get(
                name, "/".join([parts[0], "tutorial"] + parts[2:]))
            pairs.append((name, res[name], res.get(base), base))
    out = ["| case | ms (process CPU) | PCL tutorial | tutorial ms | faster |",
           "|---|---:|---|---:|---:|"]
    for name, r, b, base in pairs:
        out.append("| {} | {} | {} | {} | {} |".format(
            name, fmt(r["cpu_ms"]), base if b else "", fmt(b["cpu_ms"]) if b else "",
            f"{b['cpu_ms'] / r['cpu_ms']:.2f}x" if b and r["cpu_ms"] else ""))
    return out


def loadgen_tables(lg):
    groups = {}
    for k, v in lg.items():
        phase, _, key = k.partition(".")
        groups.setdefault(phase, []).append((key, v))
    out = []
    for phase, items in groups.items():
        out += [f"**{phase}**: " + ", ".join(f"{k} {fmt(v)}" for k, v in items), ""]
    return out


def targets_table(r):
    out = ["| target | bar | this run | met |", "|---|---:|---:|---|"]
    for name, unit, get, bar, lower in TARGETS:
        v = get(r)
        op = "<=" if lower else ">="
        if v is None:
            out.append(f"| {name} | {op} {fmt(bar)} {unit} | not measured | - |")
            continue
        ok = v <= bar if lower else v >= bar
        out.append(f"| {name} | {op} {fmt(bar)} {unit} | {fmt(v)} {unit} | "
                   f"{'yes' if ok else '**no**'} |")
    return out


def time_split(lg):
    total = lg.get("classify1.server_p50_ms")
    if not total:
        return ["Not measured in this run (loadgen did not run)."]
    out = ["| stage | p50 ms | share of the server's p50 |", "|---|---:|---:|"]
    for stage in ("decode", "segmentation", "descriptors", "matching"):
        v = lg.get(f"classify1.server_p50_{stage}_ms")
        if v is not None:
            out.append(f"| {stage} | {fmt(v)} | {100 * v / total:.0f}% |")
    out.append(f"| whole Classify | {fmt(total)} | 100% |")
    return out


def main():
    r = load_all(sys.argv[1])
    m = r["meta"]
    lines = [
        "# mugshot performance",
        "",
        "Every figure here was written by `deploy/benchmark.sh` from one run of",
        "`tests/bench/run_all.sh` (`tests/bench/performance_doc.py` turns its JSON",
        "into these tables); nothing is typed by hand. Each micro-benchmark runs",
        "beside its baseline in the same process, so a ratio holds on a noisy",
        "machine even where an absolute time does not.",
        "",
        "## Running the benchmarks",
        "",
        "```sh",
        "cmake --preset default && cmake --build --preset default   # benchmarks build by default",
        "deploy/benchmark.sh                 # full run (medians of 5), rewrites this file",
        "tests/bench/run_all.sh build        # the same run, results in build/bench-results/ only",
        "tests/bench/run_all.sh build --tiny # every case once on tiny inputs (CTest: bench_smoke)",
        "tests/bench/run_all.sh build --filter 'knn/'   # a subset",
        "```",
        "",
        "| binary | what | baseline, same process |",
        "|---|---|---|",
        "| `knn_bench` | top-10 over 1k / 10k / 100k views per metric through `mugshot::VfhIndex`; recall@10 against an exact scan; the model set's load and first Classify | `flann::Index` with `LinearIndexParams`, the same distance |",
        "| `wire_bench` | encode + decode of 3 real Kinect VGA frames per depth and colour codec | PCL's `OctreePointCloudCompression` (1 mm / 8-bit colour, and `MED_RES_ONLINE_COMPRESSION_WITH_COLOR`) |",
        "| `scene_bench` | `SegmentScene`, `ComputeDescriptors` and `RecognizeScene` on real scenes and the vfh-kitchen clusters, process CPU | PCL's cluster-extraction and VFH tutorials |",
        "| `loadgen` | a spawned `mugshotd`: bulk ingest, Classify of a real VGA frame with 1, 4 and 8 clients, cold start and restart on 100k views | absolute targets |",
        "",
        "Data: `../shared/data` (`MUGSHOT_DATA_DIR` overrides); without it the",
        "data cases are skipped. Sources: `tests/bench/`.",
        "",
        "## The machine",
        "",
        f"- Run of {m.get('date', '?')} on commit `{m.get('commit', '?')}`.",
        f"- {m.get('cores', '?')} cores, {m.get('cpu', '?')}; "
        f"{m.get('build_type', 'RelWithDebInfo')} build.",
        f"- Load average before the run: {m.get('load_before', '?')}; after: "
        f"{m.get('load_after', '?')}. Above about {m.get('cores', 2)} the",
        "  machine was shared and wall-clock figures are inflated; CPU times and",
        "  same-run ratios are the figures to compare.",
        "",
        "## Targets",
        "",
    ]
    lines += targets_table(r)
    lines += ["", "## Where a Classify's time goes", "",
              "One client, the real VGA milk scene (RVL depth + JPEG 90 colour),",
              "server-side medians of each stage (`loadgen`, `classify1`):", ""]
    lines += time_split(r["lg"])
    lines += ["", "## kNN top-10 (`knn_bench`)", ""] + knn_table(r["knn"])
    lines += ["", "## Wire: a VGA RGB-D frame (`wire_bench`)", ""] + wire_table(r["wire"])
    lines += ["", "## Segmentation, descriptors, pipeline (`scene_bench`)", ""]
    lines += scene_table(r["scene"])
    lines += ["", "## End to end (`loadgen`, wall clock)", ""]
    lines += loadgen_tables(r["lg"])
    print("\n".join(lines).rstrip() + "\n")


if __name__ == "__main__":
    main()
