#!/usr/bin/env python3
"""Assembles docs/EVALUATION.md from the reports `mugshot eval` wrote under
docs/evaluation/<scenario>/ (report.json, report.md, COMMAND). Called by
deploy/evaluate.sh; every figure comes from those reports.

  evaluation_doc.py VIEWS DATE > docs/EVALUATION.md"""
import json
import os
import re
import sys

ROOT = "docs/evaluation"
# The order of the headline table and of the sections.
ORDER = ["paper", "multi", "unknown", "shift-noisy", "shift-qvga", "shift-d435",
         "shift-far", "kitchen", "wrgbd-1-4", "wrgbd-4-1", "wrgbd-1-4-off",
         "wrgbd-4-1-off", "wrgbd-unknown", "wrgbd-scene-1-4", "wrgbd-sides",
         "mosd"]
STAGES = ("vfh", "vfh+geometry", "vfh+geometry+color")
# The sections of a recognition report that this page keeps; the per-metric
# table and the matrices of the partial cascades stay in the full report.
KEEP = ("Recognition per stage setting", "Baselines",
        "Confusion matrix: vfh+geometry+color", "Errors: vfh+geometry+color",
        "Checks")


def pct(v):
    return "-" if v is None else "%.2f%%" % (100 * v)


def scenarios():
    present = [s for s in ORDER
               if os.path.exists(os.path.join(ROOT, s, "report.json"))]
    others = sorted(s for s in os.listdir(ROOT)
                    if s not in ORDER and
                    os.path.exists(os.path.join(ROOT, s, "report.json")))
    return present + others


def report(s):
    with open(os.path.join(ROOT, s, "report.json")) as f:
        return json.load(f)


def baseline(r, prefix):
    for b in r.get("baselines", []):
        if b.get("method", "").startswith(prefix) and b.get("accuracy") is not None:
            return b["accuracy"]
    return None


def recognition_row(s, r):
    metric = r.get("matrix_metric", "chi2")
    settings = r.get("settings", {})
    held = set(r.get("holdout", []))
    cells = []
    for st in STAGES:
        x = settings.get(f"{st}/{metric}")
        cells.append(x.get("known_accuracy") if x else None)
    full = settings.get(f"vfh+geometry+color/{metric}", {})
    conf = full.get("confusion", {})
    known = sum(sum(row.values()) for t, row in conf.items() if t not in held)
    as_unknown = sum(row.get("unknown", 0) for t, row in conf.items()
                     if t not in held)
    unknown = (f"{pct(full['unknown_rate'])} ({full['unknown_total']})"
               if full.get("unknown_total") else "-")
    pcl = baseline(r, "PCL tutorial") or baseline(r, "PCL's VFH")
    rgb = baseline(r, "RGB histogram")
    return {
        "name": s, "metric": metric, "stages": cells,
        "known_as_unknown": (as_unknown / known) if known and r.get(
            "unknown_enabled", True) else None,
        "unknown": unknown, "ece": full.get("ece"), "pcl": pcl, "rgb": rgb,
        "baselines": [(b["method"], b["accuracy"]) for b in r.get("baselines", [])
                      if b.get("accuracy") is not None],
    }


def headline(rows):
    out = ["| scenario | metric | vfh | vfh+geometry | vfh+geometry+color | "
           "known as unknown | unknowns rejected | ECE | PCL's VFH 1-NN | "
           "RGB histogram 1-NN |",
           "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for x in rows:
        out.append("| [{0}](#{0}) | {1} | {2} | {3} | {4} | {5} | {6} | {7} |".format(
            x["name"], x["metric"], " | ".join(pct(v) for v in x["stages"]),
            pct(x["known_as_unknown"]), x["unknown"],
            "-" if x["ece"] is None else "%.3f" % x["ece"],
            pct(x["pcl"]), pct(x["rgb"])))
    return out


def worse_notes(rows):
    notes = []
    for x in rows:
        vfh, geo, full = x["stages"]
        if full is None:
            continue
        best_partial = max((v for v in (vfh, geo) if v is not None), default=None)
        if best_partial is not None and full < best_partial:
            which = "vfh+geometry" if geo == best_partial else "vfh"
            notes.append(f"- **{x['name']}**: the full cascade ({pct(full)}) is "
                         f"below {which} ({pct(best_partial)}): the colour stage "
                         "costs views here.")
        for method, acc in x["baselines"]:
            if full < acc:
                notes.append(f"- **{x['name']}**: the full cascade ({pct(full)}) "
                             f"is below the baseline {method} ({pct(acc)}).")
    return notes or ["- In no scenario is the full cascade below a partial "
                     "cascade or a baseline."]


def segmentation_table(names):
    out = ["| scenario | method | objects covered | mean IoU | over-segmented | "
           "under-segmented | median ms |", "|---|---|---:|---:|---:|---:|---:|"]
    for s in names:
        r = report(s)
        for m in [r["server"]] + r.get("baselines", []):
            out.append("| [{}](#{}) | {} | {} / {} ({}) | {:.3f} | {} | {} | {:.1f} |".format(
                s, s, m["method"], m["covered"], m["objects"], pct(m["coverage"]),
                m["mean_iou"], m["over_segmented"], m["under_segmented"],
                m["median_ms"]))
    return out


def relink(line, s):
    # Pictures and links of a report are relative to its own folder.
    return re.sub(r"\]\((?!https?:|/|#)([^)]+)\)", rf"](evaluation/{s}/\1)", line)


def sections(s):
    with open(os.path.join(ROOT, s, "report.md")) as f:
        lines = f.read().splitlines()
    head, parts, cur = [], [], None
    for line in lines:
        if line.startswith("## "):
            cur = [line]
            parts.append(cur)
        elif cur is None:
            head.append(line)
        else:
            cur.append(line)
    return head, parts


def scenario_section(s, segmentation):
    head, parts = sections(s)
    with open(os.path.join(ROOT, s, "COMMAND")) as f:
        command = f.read().strip()
    title = head[0][2:] if head and head[0].startswith("# ") else s
    out = ["", "---", "", f"<a id=\"{s}\"></a>", "", f"## {s}: {title}", "",
           f"Command: `{command}`", "",
           f"Full report (every metric and stage setting): "
           f"[docs/evaluation/{s}/report.md](evaluation/{s}/report.md).", ""]
    out += [relink(l, s) for l in head[1:]]
    for part in parts:
        name = part[0][3:]
        if segmentation:
            if name.startswith("Frames"):
                continue
        elif not name.startswith(KEEP):
            continue
        out += ["### " + name] + [relink(l, s) for l in part[1:]]
    return out


METHOD = """## Method and caveats

- **What is counted.** vfh, vfh+geometry, vfh+geometry+color: the share of
  the known objects' test views given their right label, at the metric in
  the table (the scenario's matrix metric; the full reports have every
  metric). Known as unknown: known views answered `unknown`. Unknowns
  rejected: views of objects never uploaded that came back `unknown`. ECE:
  expected calibration error of the full cascade's confidence (10 bins).
  The baselines never answer unknown, so a held-out object counts against
  them.
- **Thresholds come from the training views.** The unknown thresholds and
  the confidence calibration are fitted on the database's own views
  (leave-one-out within the training set); no test view is seen.
- **Synthetic sets** come from `mugshot synth` (the virtual Kinect-class
  sensor, `core/sim/`). paper: train seed 7, test seed 8; multi: three
  objects per scene, seed 9; unknown: teddy_bear and cow_mug never uploaded;
  shift-*: trained on the paper set, tested on seed 11 rendered by another
  sensor model or from farther away.
- **Seeds seen during development.** Seeds 7, 8 and 9 and the seed-8 sets of
  the other sensor models were looked at while the segmentation and the
  cascade were tuned, and so was seed 11 (its reports showed mugs seen from
  steeply above split in two; the halves rule, `core/src/scene_refine.h`,
  was then developed on seeds 21-23 of the noisy and d435 sensors). None of
  the synthetic figures is on unseen data.
- **Real data** (`../shared/data`, provenance in its README): vfh-kitchen,
  real stereo clusters from PCL's VFH tutorial (12 objects and `box/`),
  leave-one-view-out; wrgbd, 5 apples and 3 balls of the Washington RGB-D
  Object Dataset at two camera elevations (sequence 1 about 30 degrees above
  the turntable, 4 about 60), leave-sequence-out: trained on one elevation
  and tested on the other (ball_3 has no sequence 4, so in 4-1 it is an
  object the server never saw); wrgbd-sides trains on the first half of
  each turn of both elevations and tests on the other half; wrgbd-scene
  sends the whole crop and lets the server segment it. Both wrgbd sequences
  were looked at during development, so these figures are not on unseen
  views either; the figures the team measures on views it does not have are
  the test.
- **mOSD** (45 real Kinect tabletop frames with per-point ground truth):
  segmentation only, scored per ground-truth object by its best IoU."""


def main():
    views, date = sys.argv[1], sys.argv[2]
    names = scenarios()
    seg = [s for s in names if "server" in report(s)]
    rec = [s for s in names if s not in seg]
    rows = [recognition_row(s, report(s)) for s in rec]
    out = ["# Evaluation", "",
           f"Generated by `deploy/evaluate.sh --views {views}` on {date}. Every",
           "figure is from a report `mugshot eval` wrote (docs/evaluation/<scenario>/,",
           "with the exact command in its COMMAND file); nothing is typed by hand.",
           "", "## Headline", ""]
    if rows:
        out += ["Recognition: the share of known objects' views recognised, by "
                "stage setting, beside the baselines run in the same evaluation.", ""]
        out += headline(rows)
        out += ["", "Where a stage or the cascade does worse than something "
                "simpler:", ""] + worse_notes(rows)
    if seg:
        out += ["", "Segmentation, beside PCL's segmenters run on the same frames:", ""]
        out += segmentation_table(seg)
    out += ["", METHOD]
    for s in rec + seg:
        out += scenario_section(s, s in seg)
    print("\n".join(out).rstrip() + "\n")


if __name__ == "__main__":
    main()
