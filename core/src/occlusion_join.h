// Joining the parts of one object that an object in front of it splits in
// two on an organized frame: a box behind a can comes back as its left and
// its right part. Two clusters are joined when, along the image rows (or
// columns) they share, the pixels between them show a nearer cluster (or
// no return), the surface continues across the gap (each part's depth
// slope at its edge extrapolates to the other's edge), and their colours
// agree. Private to mugshot_core.
//
// Contract: pure, no state, safe to call concurrently. Lengths in metres.
// Non-finite points are skipped. A scene that is not organized (height 1)
// returns the objects unchanged. Cost: O(K^2 x (rows + columns)) for the K
// largest clusters (at most OcclusionRule::max_clusters), each row or
// column walked once per pair.
#pragma once

#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/segmentation.h"

namespace mugshot {
namespace internal {

struct OcclusionRule {
  // Only the largest clusters are paired: the cost is quadratic in them.
  int max_clusters = 32;
  // A gap wider than this many pixels is not bridged.
  int max_gap_px = 160;
  // The occluder lies at least this much nearer than both parts' edges.
  float min_occluder_margin_m = 0.01f;
  // A row is explained when this share of its gap pixels are occluder (or
  // no return) and at least min_occluder_share are occluder.
  float min_explained_share = 0.9f;
  float min_occluder_share = 0.5f;
  // Surface continuity: the point one part's edge slope predicts at the
  // other's edge is within continuity_m plus continuity_share of the
  // distance between the two edges, both ways.
  float continuity_m = 0.02f;
  float continuity_share = 0.1f;
  // Rows (or columns) that must be explained and continuous: at least
  // min_rows, and min_row_share of the rows both parts span.
  int min_rows = 4;
  float min_row_share = 0.3f;
  float min_continuous_share = 0.35f;
  // Mean chromaticity (r, g of r + g + b) within this distance (L1) and
  // mean intensities within this ratio: loose, since a printed box shows
  // different print on its two sides of the occluder, and the light falls
  // differently on them.
  float max_chroma_l1 = 0.1f;
  float max_intensity_ratio = 1.7f;
};

// Returns the objects with occluded parts joined (indices sorted, points
// rebuilt), largest first; objects that join nothing are unchanged.
std::vector<ObjectCluster> JoinOccludedParts(const Cloud& scene,
                                             std::vector<ObjectCluster> objects,
                                             const OcclusionRule& rule);

}  // namespace internal
}  // namespace mugshot
