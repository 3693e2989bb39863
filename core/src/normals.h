// Surface normals of the descriptors (descriptors.cc): a radius
// neighbourhood's plane per query point, computed on a uniform grid in
// float lanes, or by pcl::NormalEstimation where the grid would be too
// large. Private to mugshot_core; the descriptor tests call it directly.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "mugshot/core/cloud.h"
#include "mugshot/core/status.h"

namespace mugshot {
namespace internal {

// The normals ComputeDescriptors uses: for each query point, the plane of
// the `surface` points strictly closer than radius_m, oriented towards the
// origin (the sensor); curvature as PCL defines it. Equal, up to float
// rounding, to pcl::NormalEstimation with a KdTree radius search on the same
// surface (same neighbour set; the covariance is summed in a different order
// and precision). NaN surface points are ignored; a NaN query, or one with
// fewer than 3 neighbours, gets a NaN normal (as PCL). Output: one normal
// per query, same order. Errors: kInvalidArgument for a non-finite or
// non-positive radius. Thread-safe.
StatusOr<pcl::PointCloud<pcl::Normal>> ComputeNormals(const Cloud& queries,
                                                      const Cloud& surface,
                                                      float radius_m);

// The normals of `queries` from the neighbours closer than `radius` in
// `surface` (finite), oriented towards the origin: the grid (see
// normals.cc), or pcl::NormalEstimation where the grid would be too large.
// cells_per_radius (> 0) sets the grid's cells to radius / cells_per_radius
// (the cost, not the neighbours found). May throw (PCL).
void RadiusNormals(const Cloud::ConstPtr& queries,
                   const Cloud::ConstPtr& surface, float radius,
                   pcl::PointCloud<pcl::Normal>* normals,
                   float cells_per_radius = 2.0f);

}  // namespace internal
}  // namespace mugshot
