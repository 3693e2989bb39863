// Points as a segmentation mask hands them over, for the tests of the
// cluster filters (cluster_filter.h, flying_pixels.h): grey points, and a
// sphere cap sampled as densely as a Kinect sees one.
#pragma once

#include <cmath>

#include "mugshot/core/cloud.h"

namespace mugshot::testing {

// A grey point (r = g = b = 100) at x, y, z metres.
inline Point GreyPoint(float x, float y, float z) {
  Point p;
  p.x = x;
  p.y = y;
  p.z = z;
  p.r = p.g = p.b = 100;
  return p;
}

// A 6 cm sphere cap facing the camera, its rim at depth cz, ~1 mm apart (a
// Kinect mask at 0.7 m).
inline void AddCap(Cloud* c, float cx, float cy, float cz) {
  for (float u = -0.03f; u <= 0.03f; u += 0.001f) {
    for (float v = -0.03f; v <= 0.03f; v += 0.001f) {
      const float r2 = u * u + v * v;
      if (r2 > 0.03f * 0.03f) continue;
      c->push_back(GreyPoint(cx + u, cy + v, cz - std::sqrt(0.03f * 0.03f - r2)));
    }
  }
}

}  // namespace mugshot::testing
