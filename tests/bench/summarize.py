#!/usr/bin/env python3
"""Turns run_all.sh's JSON outputs into Markdown tables of medians, each
mugshot case next to its baseline from the same run (ratio = baseline / ours,
so > 1 means mugshot is faster). Usage: summarize.py RESULTS_DIR"""
import json
import os
import sys

BASELINES = [
    ("knn/mugshot/", "knn/flann_linear/"),
    ("seg/mugshot/", "seg/tutorial/"),
    ("pipeline/mugshot/", "pipeline/tutorial/"),
]
FIXED = {
    "desc/mugshot/all_stages": "desc/tutorial/normals_r3cm+vfh",
}
WIRE_BASE = "wire/baseline/octree_1mm_rgb8"
SKIP = {"iterations", "real_time", "cpu_time", "time_unit", "name", "run_name",
        "run_type", "repetitions", "repetition_index", "threads",
        "aggregate_name", "aggregate_unit", "family_index",
        "per_family_instance_index"}


def load(path):
    with open(path) as f:
        data = json.load(f)
    out = {}
    for b in data.get("benchmarks", []):
        if b.get("run_type") == "aggregate" and b.get("aggregate_name") != "median":
            continue
        # MeasureProcessCPUTime() appends "/process_time" to every name.
        name = b.get("run_name", b["name"]).replace("/process_time", "")
        scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
        out[name] = {
            "real_ms": b["real_time"] * scale,
            "cpu_ms": b["cpu_time"] * scale,
            "counters": {k: v for k, v in b.items()
                         if k not in SKIP and isinstance(v, (int, float))},
            "error": b.get("error_message"),
        }
    return out


def baseline_of(name):
    if name in FIXED:
        return FIXED[name]
    for ours, base in BASELINES:
        if name.startswith(ours):
            return base + name[len(ours):]
    if name.startswith("wire/frame/"):
        return WIRE_BASE
    return None


def fmt(v):
    if abs(v) >= 1000:
        return f"{v:.0f}"
    if abs(v) >= 10:
        return f"{v:.1f}"
    return f"{v:.3g}"


def main():
    d = sys.argv[1]
    for fname in ("knn_bench.json", "wire_bench.json", "scene_bench.json"):
        path = os.path.join(d, fname)
        if not os.path.exists(path):
            continue
        res = load(path)
        print(f"\n### {fname}\n")
        print("| case | real ms | cpu ms | baseline cpu ms | ratio (cpu) | counters |")
        print("|---|---:|---:|---:|---:|---|")
        for name, r in res.items():
            base = baseline_of(name)
            b = res.get(base) if base else None
            ratio = (f"{b['cpu_ms'] / r['cpu_ms']:.2f}x"
                     if b and r["cpu_ms"] > 0 else "")
            counters = ", ".join(f"{k}={fmt(v)}" for k, v in
                                 sorted(r["counters"].items()))
            if r["error"]:
                counters = "ERROR " + r["error"]
            print(f"| {name} | {fmt(r['real_ms'])} | {fmt(r['cpu_ms'])} | "
                  f"{fmt(b['cpu_ms']) if b else ''} | {ratio} | {counters} |")
    lg = os.path.join(d, "loadgen.json")
    if os.path.exists(lg):
        with open(lg) as f:
            data = json.load(f)
        print("\n### loadgen.json\n")
        print("| figure | value |")
        print("|---|---:|")
        for k, v in data.items():
            print(f"| {k} | {fmt(v)} |")


if __name__ == "__main__":
    main()
