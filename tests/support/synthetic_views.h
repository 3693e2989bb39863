// Synthetic single-object views for client/CLI integration tests that must
// run without the shared sensor data: the camera-facing surface of a
// cylinder, a box or a sphere about 0.9 m in front of the camera (camera
// frame: x right, y down, z forward; metres), with 0.5 mm Gaussian noise and
// a yaw drawn from the seed, so every seed gives a different (but similar)
// view. Deterministic for a given seed on a given standard library.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>

#include "mugshot/wire/codec.h"

namespace mugshot::testing {

enum class Shape { kCylinder, kBox, kSphere };

inline const char* ShapeName(Shape s) {
  switch (s) {
    case Shape::kCylinder: return "can";
    case Shape::kBox: return "box";
    case Shape::kSphere: return "ball";
  }
  return "?";
}

inline wire::Points SyntheticView(Shape shape, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.0005f);
  std::uniform_real_distribution<float> yaw_dist(-0.6f, 0.6f);
  const float yaw = yaw_dist(rng);
  const float cy = std::cos(yaw), sy = std::sin(yaw);
  const float centre[3] = {0.02f, 0.0f, 0.9f};
  const float step = 0.0025f;
  uint8_t colour[3] = {200, 40, 40};
  if (shape == Shape::kBox) colour[0] = 40, colour[1] = 180, colour[2] = 60;
  if (shape == Shape::kSphere) colour[0] = 50, colour[1] = 70, colour[2] = 200;

  wire::Points out;
  // p, n in the object frame (y down = vertical); yawed about y, then moved.
  auto emit = [&](float px, float py, float pz, float nx, float ny, float nz) {
    const float x = cy * px + sy * pz, z = -sy * px + cy * pz;
    const float wnx = cy * nx + sy * nz, wnz = -sy * nx + cy * nz;
    const float wx = centre[0] + x, wy = centre[1] + py, wz = centre[2] + z;
    // Visible when the surface faces the camera at the origin.
    if (wnx * -wx + ny * -wy + wnz * -wz <= 0.0f) return;
    out.xyz.insert(out.xyz.end(),
                   {wx + noise(rng), wy + noise(rng), wz + noise(rng)});
    out.rgb.insert(out.rgb.end(), {colour[0], colour[1], colour[2]});
  };

  const float kPi = 3.14159265f;
  if (shape == Shape::kCylinder) {  // r 3.3 cm, h 12 cm
    const float r = 0.033f, h = 0.12f;
    for (float y = -h / 2; y <= h / 2; y += step) {
      for (float t = 0; t < 2 * kPi; t += step / r) {
        emit(r * std::cos(t), y, r * std::sin(t), std::cos(t), 0, std::sin(t));
      }
    }
  } else if (shape == Shape::kBox) {  // 10 x 16 x 6 cm (x, y, z)
    const float hx = 0.05f, hy = 0.08f, hz = 0.03f;
    for (float a = -hx; a <= hx; a += step) {
      for (float b = -hy; b <= hy; b += step) {
        emit(a, b, -hz, 0, 0, -1);
        emit(a, b, hz, 0, 0, 1);
      }
    }
    for (float a = -hz; a <= hz; a += step) {
      for (float b = -hy; b <= hy; b += step) {
        emit(-hx, b, a, -1, 0, 0);
        emit(hx, b, a, 1, 0, 0);
      }
    }
    for (float a = -hx; a <= hx; a += step) {
      for (float b = -hz; b <= hz; b += step) emit(a, -hy, b, 0, -1, 0);
    }
  } else {  // sphere r 6 cm
    const float r = 0.06f;
    for (float phi = -kPi / 2; phi <= kPi / 2; phi += step / r) {
      const float ring = r * std::cos(phi);
      const float dt = ring > step ? step / ring : 2 * kPi;
      for (float t = 0; t < 2 * kPi; t += dt) {
        const float nx = std::cos(phi) * std::cos(t);
        const float ny = std::sin(phi);
        const float nz = std::cos(phi) * std::sin(t);
        emit(r * nx, r * ny, r * nz, nx, ny, nz);
      }
    }
  }
  return out;
}

// Writes points as a binary PCD with fields x y z rgb (PCL's packed float
// rgb), readable by pcl::io::loadPCDFile. False on I/O failure.
inline bool WriteBinaryPcd(const std::string& path, const wire::Points& p) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return false;
  const size_t n = p.size();
  std::fprintf(f,
               "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\n"
               "TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH %zu\nHEIGHT 1\n"
               "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS %zu\nDATA binary\n",
               n, n);
  bool ok = true;
  for (size_t i = 0; i < n && ok; ++i) {
    float rec[4] = {p.xyz[3 * i], p.xyz[3 * i + 1], p.xyz[3 * i + 2], 0};
    const uint32_t rgb = (uint32_t{p.rgb[3 * i]} << 16) |
                         (uint32_t{p.rgb[3 * i + 1]} << 8) | p.rgb[3 * i + 2];
    std::memcpy(&rec[3], &rgb, 4);
    ok = std::fwrite(rec, sizeof(rec), 1, f) == 1;
  }
  return std::fclose(f) == 0 && ok;
}

}  // namespace mugshot::testing
