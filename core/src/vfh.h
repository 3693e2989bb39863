// The Viewpoint Feature Histogram of the descriptors (descriptors.cc), as
// published (Rusu et al., IROS 2010) rather than as PCL 1.13 computes it
// (see DescriptorOptions in descriptors.h). Private to mugshot_core; the
// descriptor tests call it directly.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/status.h"

namespace mugshot {
namespace internal {

// VFH of a cluster with the caller's normals (one per point, same order),
// viewpoint at the origin. Points with a NaN position or normal are skipped;
// fewer than 3 usable points -> kInvalidArgument. renormalize=false returns
// the raw histogram in PCL's VFHSignature308 layout and scale (blocks of
// ~100 with normalize_bins); true applies epsilon smoothing, sum 1.
StatusOr<std::vector<float>> ComputeVfh(
    const Cloud& cluster, const pcl::PointCloud<pcl::Normal>& normals,
    const DescriptorOptions& options, bool renormalize);

}  // namespace internal
}  // namespace mugshot
