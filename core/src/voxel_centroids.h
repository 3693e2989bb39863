// The voxel grid of the descriptors (descriptors.cc): pcl::VoxelGrid's
// centroids computed without its sort. Private to mugshot_core. A pure
// function, safe to call from any number of threads.
#pragma once

#include "mugshot/core/cloud.h"

namespace mugshot {
namespace internal {

// pcl::VoxelGrid's output for a finite, dense cloud, computed without its
// sort: the same voxel of each point (PCL's float expressions, copied from
// pcl/filters/impl/voxel_grid.hpp 1.13), the same output order (ascending
// voxel index), each voxel's x, y, z the float mean of its points. PCL sums
// a voxel's points in the order its unstable sort leaves them, this sums
// them in input order (a stable radix sort): the centroids agree up to
// rounding. Colour is not averaged (the sampled cloud only feeds normals
// and VFH). Returns false where PCL would not voxelise (integer index
// overflow: PCL then returns the input); the caller then uses PCL.
bool VoxelCentroids(const Cloud& in, float leaf, Cloud* out);

// Whether every voxel index of the box [min_p, max_p] at `leaf` (> 0) fits
// an int, as VoxelCentroids and pcl::VoxelGrid compute it (floor of a
// coordinate over the leaf). Where it does not, both would convert an
// out-of-range float to int (undefined): a cluster 1e8 m away at a 5 mm
// leaf. NaN bounds do not fit.
bool VoxelIndicesFit(const Eigen::Vector3f& min_p,
                     const Eigen::Vector3f& max_p, float leaf);

}  // namespace internal
}  // namespace mugshot
