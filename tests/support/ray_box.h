// Ray / axis-aligned box intersection for the tests' tiny ray casters
// (tests/integration/synthetic.h, pinhole_frame.h).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace mugshot::testing {

// Slab test of the ray o + t d (t >= 0) against the box [lo, hi]. Returns
// true and the entry parameter in *t when it hits; a zero direction
// component hits only when o lies inside that slab.
inline bool RayHitsBox(const Eigen::Vector3f& o, const Eigen::Vector3f& d,
                       const Eigen::Vector3f& lo, const Eigen::Vector3f& hi,
                       float* t) {
  float t0 = 0.0f, t1 = std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-9f) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    float ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  *t = t0;
  return true;
}

}  // namespace mugshot::testing
