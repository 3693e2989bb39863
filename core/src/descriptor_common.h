// Helpers shared by the descriptor files (descriptors.cc, normals.cc,
// vfh.cc, geometry.cc, color_histogram.cc): finiteness tests, the finite
// points of a cloud, and the normalised supporting plane. Private to
// mugshot_core. Pure functions, safe to call from any number of threads.
#pragma once

#include <pcl/point_types.h>

#include <Eigen/Core>
#include <cmath>
#include <optional>

#include "mugshot/core/cloud.h"

namespace mugshot {
namespace internal {

inline bool IsFinite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

inline bool IsFinite(const pcl::Normal& n) {
  return std::isfinite(n.normal_x) && std::isfinite(n.normal_y) &&
         std::isfinite(n.normal_z);
}

// The points of `in` with finite coordinates, in order, as a dense cloud.
Cloud::Ptr FiniteCopy(const Cloud& in);

// Normalised plane with the sensor on its positive side, or nullopt when the
// coefficients cannot describe a plane.
std::optional<Eigen::Vector4d> NormalisePlane(const Eigen::Vector4f& plane);

}  // namespace internal
}  // namespace mugshot
