// Deterministic synthetic test inputs for the server tests: box-shaped
// clusters and an RGB-D frame of a box standing on a tilted plane. Metres,
// camera frame (x right, y down, z forward). Header-only; no randomness.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "mugshot/wire/codec.h"
#include "ray_box.h"

namespace mugshot::testing {

struct Rgb {
  uint8_t r, g, b;
};

// The supporting plane of the synthetic scenes: normal towards the sensor,
// through (0, 0.2, 1.2).
inline Eigen::Vector4f ScenePlane() {
  const Eigen::Vector3f n = Eigen::Vector3f(0.0f, -0.8f, -0.6f).normalized();
  const Eigen::Vector3f p0(0.0f, 0.2f, 1.2f);
  return Eigen::Vector4f(n.x(), n.y(), n.z(), -n.dot(p0));
}

// Orthonormal plane frame: origin on the plane, columns (u, up, w).
inline void PlaneFrame(Eigen::Matrix3f* axes) {
  const Eigen::Vector4f pl = ScenePlane();
  const Eigen::Vector3f up = pl.head<3>();
  const Eigen::Vector3f u = Eigen::Vector3f::UnitX();
  const Eigen::Vector3f w = u.cross(up).normalized();
  axes->col(0) = u;
  axes->col(1) = up;
  axes->col(2) = w;
}

// A box of sides (sx along x, height h, sz) standing on ScenePlane() at
// plane point (0, 0.2, 1.2) shifted by `offset_x` metres along x. The
// visible surface is sampled as the sensor would see it, on a grid of
// `step` metres in the plane frame: the top and the two faces towards the
// sensor.
inline wire::Points MakeBoxCluster(float sx, float h, float sz, Rgb color,
                                   float offset_x = 0.0f,
                                   float step = 0.003f) {
  Eigen::Matrix3f axes;
  const Eigen::Vector3f origin(offset_x, 0.2f, 1.2f);
  PlaneFrame(&axes);
  wire::Points pts;
  auto add = [&](float a, float b, float c) {
    const Eigen::Vector3f p = origin + axes * Eigen::Vector3f(a, b, c);
    pts.xyz.insert(pts.xyz.end(), {p.x(), p.y(), p.z()});
    // Shade faces differently so colour histograms are not one bin.
    const int shade = static_cast<int>(20.0f * b / std::max(h, 1e-3f));
    pts.rgb.insert(pts.rgb.end(),
                   {static_cast<uint8_t>(std::clamp(color.r + shade, 0, 255)),
                    static_cast<uint8_t>(std::clamp(color.g + shade, 0, 255)),
                    static_cast<uint8_t>(std::clamp(color.b + shade, 0, 255))});
  };
  const int nx = static_cast<int>(sx / step), nh = static_cast<int>(h / step),
            nz = static_cast<int>(sz / step);
  for (int i = 0; i <= nx; ++i) {
    for (int k = 0; k <= nz; ++k) add(-sx / 2 + i * step, h, -sz / 2 + k * step);
  }
  // The sensor lies at w > 0 in the plane frame, so the face at w = +sz/2
  // faces it; the x = -sx/2 face is added for a less symmetric shape.
  for (int i = 0; i <= nx; ++i) {
    for (int j = 0; j < nh; ++j) add(-sx / 2 + i * step, j * step, sz / 2);
  }
  for (int k = 0; k <= nz; ++k) {
    for (int j = 0; j < nh; ++j) add(-sx / 2, j * step, -sz / 2 + k * step);
  }
  return pts;
}

struct SyntheticFrame {
  wire::DepthImage depth;
  wire::ColorImage color;
  wire::Intrinsics intrinsics;
  float depth_unit_m = 0.001f;
};

// A width x height frame of uniformly random depth in 0.5-2 m (fixed seed),
// no colour: the hostile tests' noisy frame, a worst case for segmentation.
inline SyntheticFrame RandomDepthFrame(uint32_t width, uint32_t height,
                                       uint32_t seed) {
  SyntheticFrame f;
  f.depth.width = width;
  f.depth.height = height;
  f.depth.data.resize(std::size_t{width} * height);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> mm(500, 2000);
  for (uint16_t& d : f.depth.data) d = static_cast<uint16_t>(mm(rng));
  f.intrinsics = {525.0f * width / 640.0f, 525.0f * width / 640.0f,
                  width / 2.0f, height / 2.0f};
  return f;
}

// A width x height frame of ScenePlane() with one box (sx, h, sz) standing
// on it at the plane origin. Depth in millimetres; pixels whose ray misses
// everything within 3 m are 0.
inline SyntheticFrame MakeSceneFrame(uint32_t width, uint32_t height,
                                     float sx = 0.12f, float h = 0.15f,
                                     float sz = 0.08f) {
  SyntheticFrame f;
  f.intrinsics.fx = f.intrinsics.fy = 0.82f * static_cast<float>(width);
  f.intrinsics.cx = (static_cast<float>(width) - 1) / 2;
  f.intrinsics.cy = (static_cast<float>(height) - 1) / 2;
  f.depth.width = f.color.width = width;
  f.depth.height = f.color.height = height;
  f.depth.data.assign(static_cast<size_t>(width) * height, 0);
  f.color.rgb.assign(3 * static_cast<size_t>(width) * height, 0);
  const Eigen::Vector3f origin(0.0f, 0.2f, 1.2f);
  Eigen::Matrix3f axes;
  PlaneFrame(&axes);
  const Eigen::Matrix3f to_plane = axes.transpose();
  const float inf = std::numeric_limits<float>::infinity();
  for (uint32_t v = 0; v < height; ++v) {
    for (uint32_t u = 0; u < width; ++u) {
      // Ray with z = 1, so the hit parameter t is the depth.
      const Eigen::Vector3f ray((u - f.intrinsics.cx) / f.intrinsics.fx,
                                (v - f.intrinsics.cy) / f.intrinsics.fy, 1.0f);
      const Eigen::Vector3f o = to_plane * (-origin);  // sensor, plane frame
      const Eigen::Vector3f d = to_plane * ray;
      float best = inf;
      bool on_box = false;
      if (d.y() < 0) {  // the plane y = 0 in the plane frame
        best = -o.y() / d.y();
      }
      // Slab test against the box [-sx/2, sx/2] x [0, h] x [-sz/2, sz/2].
      const Eigen::Vector3f lo(-sx / 2, 0.0f, -sz / 2), hi(sx / 2, h, sz / 2);
      float t_box = 0.0f;
      if (RayHitsBox(o, d, lo, hi, &t_box) && t_box < best) {
        best = t_box;
        on_box = true;
      }
      if (!(best < 3.0f)) continue;
      const size_t i = static_cast<size_t>(v) * width + u;
      f.depth.data[i] = static_cast<uint16_t>(std::lround(best * 1000.0f));
      const Rgb c = on_box ? Rgb{200, 40, 30} : Rgb{90, 90, 100};
      f.color.rgb[3 * i] = c.r;
      f.color.rgb[3 * i + 1] = c.g;
      f.color.rgb[3 * i + 2] = c.b;
    }
  }
  return f;
}

}  // namespace mugshot::testing
