// Flying pixels: where a depth camera's pixel straddles an object's
// silhouette, it returns a depth between the object and what lies behind
// it. In a cluster cut out by a mask these points trail behind the object,
// each a few millimetres from the next, so the cluster's connectivity keeps
// them; they then set its size and shift its VFH.
#pragma once

#include <vector>

#include "mugshot/core/cloud.h"

namespace mugshot::internal {

// A point is a flying pixel when its neighbourhood is this much sparser
// than the cluster's median one. A surface's edge or a thin handle keeps
// a quarter or more of the median; a trail of flying pixels holds a
// hundredth.
inline constexpr float kFlyingPixelDensityShare = 0.1f;
// Below this many finite points a median says little: all are kept.
inline constexpr int kFlyingPixelMinPoints = 30;

// Indices (ascending) of the finite points of `cluster` that lie on a
// surface. A point's density is the number of points in the 3 x 3 x 3 block
// of cells of leaf_m around its own cell, times its squared range (a depth
// camera's points thin out with the square of the range, so a far part of
// one object is as dense as a near one); a point whose density is below
// kFlyingPixelDensityShare times the median over the finite points is
// dropped. The median is a majority's: a cluster that is mostly surface
// keeps its surface whatever its sensor's resolution or a voxel grid the
// caller applied. Fewer than kFlyingPixelMinPoints finite points, or a leaf that is not
// finite and > 0, keep every finite point. Cost O(points + 27 cells),
// whatever the points' distribution (coincident points share one cell).
// Thread-safe.
std::vector<int> WithoutFlyingPixels(const Cloud& cluster, float leaf_m);

}  // namespace mugshot::internal
