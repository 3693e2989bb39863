// A tiny ray caster for tests: organized pinhole frames of boxes on a
// table (segmentation_test's pixel-grid cases, parallel_test's
// multi-threaded RecognizeScene). Header-only, no PCL I/O (so TSan builds
// need not load libpcl_io and the OpenNI libraries it brings).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <vector>

#include "mugshot/core/cloud.h"
#include "ray_box.h"

namespace mugshot::testing {

// A width x height depth image of a horizontal table (y = table_y, normal
// -y towards the sensor) with axis-aligned boxes standing on it, rendered
// by ray casting through a pinhole camera: the kind of organized frame
// mugshotd decodes, so SegmentScene takes its pixel-grid path. Misses
// (beyond 3 m) are NaN. box_of[i] is the box pixel i shows (-1: none) and
// box_height[i] the height of that point above the table.
struct PinholeFrame {
  // base: how far above the table the box's bottom floats (0: it stands on
  // it), e.g. a table top on legs the ray caster does not draw.
  struct Box {
    float x0, x1, z0, z1, height;
    float base = 0.0f;
  };
  Cloud cloud;
  std::vector<int> box_of;
  std::vector<float> box_height;

  PinholeFrame(int width, int height, float table_y,
               const std::vector<Box>& boxes)
      : cloud(width, height) {
    const float f = 0.82f * width, cx = (width - 1) / 2.0f,
                cy = (height - 1) / 2.0f;
    box_of.assign(cloud.size(), -1);
    box_height.assign(cloud.size(), 0.0f);
    cloud.is_dense = false;
    for (int v = 0; v < height; ++v) {
      for (int u = 0; u < width; ++u) {
        const Eigen::Vector3f ray((u - cx) / f, (v - cy) / f, 1.0f);
        float best = std::numeric_limits<float>::infinity();
        int hit_box = -1;
        if (ray.y() > 0) best = table_y / ray.y();  // the table plane
        for (size_t b = 0; b < boxes.size(); ++b) {
          const Box& bx = boxes[b];
          const Eigen::Vector3f lo(bx.x0, table_y - bx.base - bx.height, bx.z0);
          const Eigen::Vector3f hi(bx.x1, table_y - bx.base, bx.z1);
          float t = 0.0f;
          if (RayHitsBox(Eigen::Vector3f::Zero(), ray, lo, hi, &t) &&
              t < best) {
            best = t;
            hit_box = static_cast<int>(b);
          }
        }
        Point& p = cloud.at(u, v);
        p.r = p.g = p.b = 128;
        if (!(best < 3.0f)) {
          p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
          continue;
        }
        const Eigen::Vector3f q = ray * best;
        p.x = q.x();
        p.y = q.y();
        p.z = q.z();
        const size_t i = static_cast<size_t>(v) * width + u;
        box_of[i] = hit_box;
        box_height[i] = table_y - q.y();
      }
    }
  }
};

}  // namespace mugshot::testing
