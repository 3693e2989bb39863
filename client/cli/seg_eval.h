// `mugshot eval --segmentation`: how well the server's scene segmentation
// finds the objects of labelled frames, beside PCL's segmenters
// (seg_baselines.h) on the same frames.
//
// A test folder holds organized .pcd frames with a per-point `label` field
// (any depth below the folder), as the Object Segmentation Database ships
// them: 0 = no return, 1-9 = the table, 10 * k + j (k >= 2) = object k.
// Each frame goes to the server as an RGB-D frame (Classify with indices;
// the server must hold at least one object) and, unless baselines are
// off, through each PCL segmenter. Every ground-truth object is scored by
// its best IoU with a returned segment (seg_score.h). The report folder
// gets report.md, report.json and frames/<frame>.png: the ground truth
// beside the server's segments, in matching colours.
#pragma once

#include "eval.h"

namespace mugshot::cli {

// Exit codes as RunEval: 0 ok, 1 server error, 2 usage/data error, 3 a
// --check bar was missed. Checks: 'coverage>=X', 'miou>=X' (the server's),
// 'baseline' (the server's coverage and mean IoU both at least the best
// PCL segmenter's).
int RunSegmentationEval(const EvalFlags& flags);

}  // namespace mugshot::cli
