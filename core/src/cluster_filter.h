// Cleaning a cluster that someone else segmented (a mask, a box crop):
// what lies wholly behind the object's surface is background.
#pragma once

#include <vector>

#include "mugshot/core/cloud.h"

namespace mugshot::internal {

// Connected components of the finite points of `cluster`: points are joined
// when their voxels' centroids lie within tolerance_m (voxels of
// tolerance_m / 2, so every join is checked against at most 62 neighbouring
// voxels). label: one per input point, -1 for a non-finite one, components
// numbered 0, 1, ... in the order of their first point; points: the size of
// each. A tolerance that is not finite and > 0 puts every finite point in
// component 0. Cost: O(points + 62 voxels), whatever the distribution
// (coincident points share one voxel). Thread-safe.
struct ComponentLabels {
  std::vector<int> label;
  std::vector<int> points;
};
ComponentLabels LabelComponents(const Cloud& cluster, float tolerance_m);

// Indices (ascending) of the finite points of `cluster` without its
// background: the largest component (the earliest on ties) is the object's
// surface, and every other component lying wholly behind it is dropped:
// along the line of sight from the sensor (the origin) to the surface's
// centroid, its nearest point is deeper than the surface's deepest point
// plus tolerance_m.
// Components beside or in front of it stay (a glass's base, a handle seen
// through a gap). Real masks bleed across the silhouette onto what lies
// behind it: the Washington RGB-D dataset's Kinect masks hold pixels of the
// wall 0.4 m behind an apple, and those would set the object's size.
// Empty or all-NaN input gives no indices. Thread-safe.
std::vector<int> WithoutBackground(const Cloud& cluster, float tolerance_m);

}  // namespace mugshot::internal
