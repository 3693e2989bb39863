// Scoring a segmentation against per-point ground truth, as `mugshot eval
// --segmentation` reports it: each ground-truth object's best overlap
// (intersection over union) with a returned segment, and counts of objects
// split into pieces (over-segmentation) and merged with others
// (under-segmentation). Pure functions on index sets; no I/O.
#pragma once

#include <cstdint>
#include <map>
#include <vector>

namespace mugshot::cli {

// An object counts as covered at this best IoU, as in the issue and the
// segmentation literature on the Object Segmentation Database.
inline constexpr double kCoveredIou = 0.5;
// A segment takes part in an object when it holds at least this share of
// the object's points and the object is at least this share of it: a
// stray fringe of a neighbour is not a merge.
inline constexpr double kPartShare = 0.15;

struct ObjectScore {
  int id = 0;            // the ground-truth object
  int points = 0;        // its labelled points with a depth return
  double best_iou = 0;   // 0 when no segment touches it
  int best_segment = -1;
  bool over = false;     // two or more segments each take part of it
  bool under = false;    // its best segment also takes part of another object
};

struct FrameScore {
  std::vector<ObjectScore> objects;  // by ground-truth id
  int segments = 0;                  // returned segments
  int covered() const;
  double mean_iou() const;
  int over() const;
  int under() const;
};

// truth: ground-truth object id per point (<= 0 = not an object: no
// return, the table, clutter without a label); segments: each returned
// segment's point indices (distinct, into the same points; a point in two
// segments counts in both). Points outside truth's range are ignored.
FrameScore ScoreSegmentation(const std::vector<int>& truth,
                             const std::vector<std::vector<int>>& segments);

}  // namespace mugshot::cli
