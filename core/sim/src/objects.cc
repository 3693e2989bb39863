#include "mugshot/sim/objects.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "random.h"

namespace mugshot::sim {
namespace {

constexpr float kPi = 3.14159265358979f;

Eigen::Affine3f Translation(float x, float y, float z) {
  return Eigen::Affine3f(Eigen::Translation3f(x, y, z));
}

Eigen::Affine3f Rotation(float angle, const Eigen::Vector3f& axis) {
  return Eigen::Affine3f(Eigen::AngleAxisf(angle, axis.normalized()));
}

// A tube of elliptic cross-section (semi-axes ry along world y, rn in the
// x/z plane) swept along a path lying in the y = 0 plane. Open ends: the
// handles it builds are embedded in a mug wall.
Mesh SweepTube(const std::vector<Eigen::Vector3f>& path, float ry, float rn,
               int sides, const Eigen::Vector3f& color) {
  Mesh m;
  m.base_color = color;
  const int n = static_cast<int>(path.size());
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f prev = path[std::max(0, i - 1)];
    const Eigen::Vector3f next = path[std::min(n - 1, i + 1)];
    const Eigen::Vector3f t = (next - prev).normalized();
    const Eigen::Vector3f y = Eigen::Vector3f::UnitY();
    const Eigen::Vector3f nrm = y.cross(t).normalized();
    for (int s = 0; s < sides; ++s) {
      const float a = 2 * kPi * s / sides;
      m.vertices.push_back(path[i] + ry * std::sin(a) * y +
                           rn * std::cos(a) * nrm);
    }
  }
  for (int i = 0; i + 1 < n; ++i) {
    for (int s = 0; s < sides; ++s) {
      const int a = i * sides + s, b = i * sides + (s + 1) % sides;
      const int c = a + sides, d = b + sides;
      m.faces.emplace_back(a, b, d);
      m.faces.emplace_back(a, d, c);
    }
  }
  return m;
}

// Circular arc in the x/z plane around (xc, zc) from angle a0 to a1.
std::vector<Eigen::Vector3f> Arc(float xc, float zc, float radius, float a0,
                                 float a1, int steps) {
  std::vector<Eigen::Vector3f> p;
  for (int i = 0; i <= steps; ++i) {
    const float a = a0 + (a1 - a0) * i / steps;
    p.emplace_back(xc + radius * std::cos(a), 0.0f, zc + radius * std::sin(a));
  }
  return p;
}

// Torus-segment handle on the +x side of a body of radius `wall_r`, between
// heights z_lo and z_hi; the ends sit just outside the wall.
Mesh TorusHandle(float wall_r, float z_lo, float z_hi, float reach,
                 float tube_r, const Eigen::Vector3f& color) {
  // Arc through (wall_r, z_lo), (wall_r + reach, mid), (wall_r, z_hi).
  const float half = (z_hi - z_lo) / 2;
  const float zc = (z_lo + z_hi) / 2;
  // Circle centre on z = zc at x = xc: (wall_r - xc)^2 + half^2 = R^2 and
  // xc + R = wall_r + reach.
  const float R = (reach * reach + half * half) / (2 * reach);
  const float xc = wall_r + reach - R;
  const float a = std::atan2(half, wall_r - xc);
  return SweepTube(Arc(xc, zc, R, -a, a, 32), tube_r, tube_r, 14, color);
}

// Profile of a mug: outer wall r_out(z), wall thickness, bottom thickness.
template <typename RadiusFn>
Mesh MugBody(float height, float wall, float bottom, RadiusFn r_out, int rings,
             int segments, const Eigen::Vector3f& color) {
  std::vector<Eigen::Vector2f> p;
  const float r0 = r_out(0.0f);
  p.emplace_back(0.0f, 0.0f);
  p.emplace_back(r0 - 0.003f, 0.0f);
  for (int i = 0; i <= rings; ++i) {
    const float z = 0.002f + (height - 0.002f) * i / rings;
    p.emplace_back(r_out(z), z);
  }
  for (int i = rings; i >= 0; --i) {
    const float z = bottom + (height - bottom) * i / rings;
    p.emplace_back(r_out(z) - wall, z);
  }
  p.emplace_back(0.0f, bottom);
  return MakeLathe(p, color, segments);
}

Mesh PlainMug(float height) {
  // Authored at 95 mm, then scaled uniformly so sizes differ only in scale.
  constexpr float kH = 0.095f, kR = 0.040f;
  const Eigen::Vector3f blue(0.12f, 0.30f, 0.68f);
  Mesh mug = MugBody(
      kH, 0.0045f, 0.007f, [](float) { return kR; }, 12, 64, blue);
  mug.Append(TorusHandle(kR + 0.0005f, 0.022f, 0.078f, 0.030f, 0.0055f, blue));
  NormalizeToBase(mug);
  TransformMesh(mug, Eigen::Affine3f(Eigen::Scaling(height / kH)));
  return mug;
}

// Hourglass body with a flat D-shaped band handle: a different silhouette
// from the plain and cow mugs. Print: a dark robot face opposite the handle.
Mesh RobotMug(const Eigen::Vector3f& body_color) {
  constexpr float kH = 0.102f;
  auto radius = [](float z) {
    return 0.0375f + 0.0045f * std::cos(2 * kPi * z / kH);
  };
  Mesh mug = MugBody(kH, 0.004f, 0.007f, radius, 40, 96, body_color);
  // D handle: out along +x at the top, down, and back in at the bottom.
  const float z_top = 0.082f, z_bot = 0.026f, out = 0.028f, corner = 0.010f;
  const float x_top = radius(z_top) - 0.001f, x_bot = radius(z_bot) - 0.001f;
  const float x_far = std::max(x_top, x_bot) + out;
  std::vector<Eigen::Vector3f> path;
  for (int i = 0; i <= 6; ++i) {
    path.emplace_back(x_top + (x_far - corner - x_top) * i / 6, 0.0f, z_top);
  }
  auto arc1 = Arc(x_far - corner, z_top - corner, corner, kPi / 2, 0.0f, 8);
  path.insert(path.end(), arc1.begin() + 1, arc1.end());
  for (int i = 1; i <= 8; ++i) {
    const float z = (z_top - corner) + ((z_bot + corner) - (z_top - corner)) * i / 8;
    path.emplace_back(x_far, 0.0f, z);
  }
  auto arc2 = Arc(x_far - corner, z_bot + corner, corner, 0.0f, -kPi / 2, 8);
  path.insert(path.end(), arc2.begin() + 1, arc2.end());
  for (int i = 1; i <= 6; ++i) {
    path.emplace_back(x_far - corner + (x_bot - (x_far - corner)) * i / 6, 0.0f,
                      z_bot);
  }
  mug.Append(SweepTube(path, 0.0075f, 0.0035f, 12, body_color));
  const Eigen::Vector3f dark(0.18f, 0.18f, 0.22f), eye(0.95f, 0.80f, 0.10f);
  PaintFaces(mug, [&](const Eigen::Vector3f& p) -> Eigen::Vector3f {
    const float r = std::hypot(p.x(), p.y());
    if (r < radius(p.z()) - 0.002f) return body_color;  // inside
    const float ang = std::atan2(p.y(), -p.x());  // 0 opposite the handle
    const float s = ang * 0.037f;                // arc length on the body
    const float z = p.z();
    if (std::abs(s) > 0.022f || z < 0.030f || z > 0.074f) return body_color;
    const Eigen::Vector2f q(s, z);
    if ((q - Eigen::Vector2f(-0.009f, 0.060f)).norm() < 0.005f) return eye;
    if ((q - Eigen::Vector2f(0.009f, 0.060f)).norm() < 0.005f) return eye;
    if (std::abs(s) < 0.012f && std::abs(z - 0.042f) < 0.0025f) return eye;
    return dark;
  });
  NormalizeToBase(mug);
  return mug;
}

Mesh CowMug() {
  constexpr float kH = 0.118f;
  auto radius = [](float z) { return 0.0465f + 0.003f * (z / kH); };
  const Eigen::Vector3f white(0.93f, 0.93f, 0.90f), black(0.07f, 0.07f, 0.07f);
  Mesh mug = MugBody(kH, 0.0045f, 0.008f, radius, 24, 96, white);
  mug.Append(TorusHandle(radius(0.06f) + 0.0005f, 0.026f, 0.096f, 0.036f,
                         0.0065f, white));
  // Patches: irregular blobs at fixed places on the outer wall.
  struct Blob {
    float angle, z, size, phase;
  };
  std::vector<Blob> blobs;
  internal::Rng rng(0xC0FFEE);
  for (int i = 0; i < 14; ++i) {
    blobs.push_back({static_cast<float>(rng.Uniform(-kPi, kPi)),
                     static_cast<float>(rng.Uniform(0.012, kH - 0.012)),
                     static_cast<float>(rng.Uniform(0.009, 0.017)),
                     static_cast<float>(rng.Uniform(0, 2 * kPi))});
  }
  PaintFaces(mug, [&](const Eigen::Vector3f& p) -> Eigen::Vector3f {
    const float r = std::hypot(p.x(), p.y());
    const float r_wall = radius(p.z());
    if (r < r_wall - 0.002f || r > r_wall + 0.0015f) return white;
    const float ang = std::atan2(p.y(), p.x());
    for (const auto& b : blobs) {
      float da = ang - b.angle;
      while (da > kPi) da -= 2 * kPi;
      while (da < -kPi) da += 2 * kPi;
      const float du = da * r_wall, dz = p.z() - b.z;
      const float theta = std::atan2(dz, du);
      const float edge = b.size * (1.0f + 0.3f * std::sin(3 * theta + b.phase) +
                                   0.15f * std::sin(5 * theta + 2 * b.phase));
      if (du * du + dz * dz < edge * edge) return black;
    }
    return white;
  });
  NormalizeToBase(mug);
  return mug;
}

Mesh TeddyBear() {
  const Eigen::Vector3f fur(0.50f, 0.32f, 0.16f), muzzle(0.74f, 0.58f, 0.42f),
      dark(0.05f, 0.04f, 0.04f);
  Mesh bear;
  auto part = [&](const Eigen::Vector3f& radii, const Eigen::Affine3f& pose,
                  const Eigen::Vector3f& color) {
    bear.Append(MakeEllipsoid(radii, color, 28, 18), pose);
  };
  part({0.045f, 0.040f, 0.055f}, Translation(0, 0, 0.075f), fur);   // body
  part({0.038f, 0.036f, 0.036f}, Translation(0, 0, 0.155f), fur);   // head
  part({0.016f, 0.018f, 0.013f}, Translation(0.031f, 0, 0.148f), muzzle);
  part({0.006f, 0.007f, 0.005f}, Translation(0.047f, 0, 0.152f), dark);  // nose
  for (float side : {-1.0f, 1.0f}) {
    part({0.004f, 0.004f, 0.004f}, Translation(0.031f, side * 0.014f, 0.165f),
         dark);  // eyes
    part({0.008f, 0.014f, 0.014f}, Translation(0, side * 0.027f, 0.184f), fur);
    part({0.014f, 0.014f, 0.035f},
         Translation(0.012f, side * 0.046f, 0.088f) *
             Rotation(side * 0.5f, Eigen::Vector3f::UnitX()) *
             Rotation(-0.35f, Eigen::Vector3f::UnitY()),
         fur);  // arms
    part({0.035f, 0.018f, 0.017f},
         Translation(0.034f, side * 0.026f, 0.017f) *
             Rotation(side * 0.25f, Eigen::Vector3f::UnitZ()),
         fur);  // legs
    part({0.003f, 0.012f, 0.012f}, Translation(0.068f, side * 0.034f, 0.017f),
         muzzle);  // foot pads
  }
  NormalizeToBase(bear);
  return bear;
}

Mesh Bottle() {
  std::vector<Eigen::Vector2f> p = {{0, 0}, {0.030f, 0}, {0.033f, 0.004f}};
  for (int i = 1; i <= 8; ++i) p.emplace_back(0.033f, 0.004f + 0.150f * i / 8);
  for (int i = 1; i <= 8; ++i) {
    const float t = i / 8.0f;
    p.emplace_back(0.033f - 0.021f * (0.5f - 0.5f * std::cos(kPi * t)),
                   0.154f + 0.045f * t);
  }
  p.emplace_back(0.012f, 0.222f);
  p.emplace_back(0.014f, 0.223f);  // cap
  p.emplace_back(0.014f, 0.238f);
  p.emplace_back(0.0f, 0.238f);
  Mesh m = MakeLathe(p, Eigen::Vector3f(0.10f, 0.42f, 0.20f), 48);
  PaintFaces(m, [](const Eigen::Vector3f& q) -> Eigen::Vector3f {
    if (q.z() > 0.221f) return {0.85f, 0.85f, 0.85f};
    if (q.z() > 0.06f && q.z() < 0.12f) return {0.90f, 0.88f, 0.75f};  // label
    return {0.10f, 0.42f, 0.20f};
  });
  NormalizeToBase(m);
  return m;
}

Mesh Bowl() {
  // Outer: a foot ring, then a sphere of radius 78 mm up to the rim; inner: a
  // flattened spheroid so the bottom stays 11 mm thick.
  constexpr float kRo = 0.078f, kRi = 0.073f, kFootR = 0.040f, kFootZ = 0.006f;
  const float t0 = std::asin(kFootR / kRo);
  const float zc = kFootZ + kRo * std::cos(t0);
  std::vector<Eigen::Vector2f> p = {{0, 0}, {kFootR - 0.002f, 0}};
  for (int i = 0; i <= 12; ++i) {
    const float t = t0 + (kPi / 2 - t0) * i / 12;
    p.emplace_back(kRo * std::sin(t), zc - kRo * std::cos(t));
  }
  for (int i = 12; i >= 1; --i) {
    const float t = kPi / 2 * i / 12;
    p.emplace_back(kRi * std::sin(t), zc - (zc - 0.011f) * std::cos(t));
  }
  p.emplace_back(0.0f, 0.011f);
  Mesh m = MakeLathe(p, Eigen::Vector3f(0.92f, 0.86f, 0.70f), 64);
  NormalizeToBase(m);
  return m;
}

Mesh CardboardBox() {
  Mesh m = MakeBox(Eigen::Vector3f(0.075f, 0.115f, 0.16f),
                   Eigen::Vector3f(0.64f, 0.49f, 0.31f), 0.01f);
  PaintFaces(m, [](const Eigen::Vector3f& q) -> Eigen::Vector3f {
    if (std::abs(q.z()) < 0.02f) return {0.80f, 0.12f, 0.10f};  // stripe
    return {0.64f, 0.49f, 0.31f};
  });
  NormalizeToBase(m);
  return m;
}

}  // namespace

Mesh MakeQuadGrid(float size_x, float size_y, float max_cell_m,
                  const Eigen::Vector3f& color) {
  Mesh m;
  m.base_color = color;
  const float cell = max_cell_m > 0 ? max_cell_m : std::max(size_x, size_y);
  const int nx = std::max(1, static_cast<int>(std::ceil(size_x / cell)));
  const int ny = std::max(1, static_cast<int>(std::ceil(size_y / cell)));
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      m.vertices.emplace_back(-size_x / 2 + size_x * i / nx,
                              -size_y / 2 + size_y * j / ny, 0.0f);
    }
  }
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 1, d = c + 1;
      m.faces.emplace_back(a, b, d);
      m.faces.emplace_back(a, d, c);
    }
  }
  return m;
}

Mesh MakeBox(const Eigen::Vector3f& size, const Eigen::Vector3f& color,
             float max_cell_m) {
  Mesh m;
  m.base_color = color;
  const float hx = size.x() / 2, hy = size.y() / 2, hz = size.z() / 2;
  const Eigen::Vector3f X = Eigen::Vector3f::UnitX(), Y = Eigen::Vector3f::UnitY();
  // +z / -z
  m.Append(MakeQuadGrid(size.x(), size.y(), max_cell_m, color),
           Translation(0, 0, hz));
  m.Append(MakeQuadGrid(size.x(), size.y(), max_cell_m, color),
           Translation(0, 0, -hz) * Rotation(kPi, X));
  // +x / -x: a grid spanning (z, y) turned to face x.
  m.Append(MakeQuadGrid(size.z(), size.y(), max_cell_m, color),
           Translation(hx, 0, 0) * Rotation(kPi / 2, Y));
  m.Append(MakeQuadGrid(size.z(), size.y(), max_cell_m, color),
           Translation(-hx, 0, 0) * Rotation(-kPi / 2, Y));
  // +y / -y: a grid spanning (x, z).
  m.Append(MakeQuadGrid(size.x(), size.z(), max_cell_m, color),
           Translation(0, hy, 0) * Rotation(-kPi / 2, X));
  m.Append(MakeQuadGrid(size.x(), size.z(), max_cell_m, color),
           Translation(0, -hy, 0) * Rotation(kPi / 2, X));
  return m;
}

Mesh MakeEllipsoid(const Eigen::Vector3f& radii, const Eigen::Vector3f& color,
                   int slices, int stacks) {
  Mesh m;
  m.base_color = color;
  slices = std::max(3, slices);
  stacks = std::max(2, stacks);
  m.vertices.emplace_back(0.0f, 0.0f, radii.z());  // north pole
  for (int i = 1; i < stacks; ++i) {
    const float th = kPi * i / stacks;
    for (int j = 0; j < slices; ++j) {
      const float ph = 2 * kPi * j / slices;
      m.vertices.emplace_back(radii.x() * std::sin(th) * std::cos(ph),
                              radii.y() * std::sin(th) * std::sin(ph),
                              radii.z() * std::cos(th));
    }
  }
  m.vertices.emplace_back(0.0f, 0.0f, -radii.z());  // south pole
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto ring = [&](int i, int j) { return 1 + (i - 1) * slices + (j % slices); };
  for (int j = 0; j < slices; ++j) m.faces.emplace_back(0, ring(1, j), ring(1, j + 1));
  for (int i = 1; i + 1 < stacks; ++i) {
    for (int j = 0; j < slices; ++j) {
      m.faces.emplace_back(ring(i, j), ring(i + 1, j), ring(i + 1, j + 1));
      m.faces.emplace_back(ring(i, j), ring(i + 1, j + 1), ring(i, j + 1));
    }
  }
  for (int j = 0; j < slices; ++j) {
    m.faces.emplace_back(south, ring(stacks - 1, j + 1), ring(stacks - 1, j));
  }
  return m;
}

Mesh MakeLathe(const std::vector<Eigen::Vector2f>& profile,
               const Eigen::Vector3f& color, int segments) {
  Mesh m;
  m.base_color = color;
  segments = std::max(3, segments);
  // Each profile point becomes a ring, or one vertex when on the axis.
  std::vector<int> first(profile.size());
  std::vector<bool> on_axis(profile.size());
  for (size_t i = 0; i < profile.size(); ++i) {
    first[i] = static_cast<int>(m.vertices.size());
    on_axis[i] = std::abs(profile[i].x()) < 1e-7f;
    if (on_axis[i]) {
      m.vertices.emplace_back(0.0f, 0.0f, profile[i].y());
      continue;
    }
    for (int j = 0; j < segments; ++j) {
      const float a = 2 * kPi * j / segments;
      m.vertices.emplace_back(profile[i].x() * std::cos(a),
                              profile[i].x() * std::sin(a), profile[i].y());
    }
  }
  auto at = [&](size_t i, int j) {
    return on_axis[i] ? first[i] : first[i] + (j % segments);
  };
  for (size_t i = 0; i + 1 < profile.size(); ++i) {
    if (on_axis[i] && on_axis[i + 1]) continue;
    for (int j = 0; j < segments; ++j) {
      const int a = at(i, j), b = at(i, j + 1), c = at(i + 1, j),
                d = at(i + 1, j + 1);
      if (a != b) m.faces.emplace_back(a, b, d);
      if (c != d) m.faces.emplace_back(a, d, c);
    }
  }
  return m;
}

std::vector<NamedMesh> PaperObjects() {
  std::vector<NamedMesh> out;
  out.push_back({"mug_tiny", PlainMug(0.065f)});
  out.push_back({"mug_medium", PlainMug(0.095f)});
  out.push_back({"mug_big", PlainMug(0.120f)});
  out.push_back({"robot_mug_white", RobotMug({0.92f, 0.92f, 0.90f})});
  out.push_back({"robot_mug_red", RobotMug({0.78f, 0.10f, 0.10f})});
  out.push_back({"cow_mug", CowMug()});
  out.push_back({"teddy_bear", TeddyBear()});
  return out;
}

std::vector<NamedMesh> DistractorObjects() {
  std::vector<NamedMesh> out;
  out.push_back({"box", CardboardBox()});
  out.push_back({"bottle", Bottle()});
  out.push_back({"bowl", Bowl()});
  return out;
}

StatusOr<Mesh> ObjectByName(const std::string& name) {
  for (auto& o : PaperObjects()) {
    if (o.name == name) return std::move(o.mesh);
  }
  for (auto& o : DistractorObjects()) {
    if (o.name == name) return std::move(o.mesh);
  }
  return NotFoundError("no procedural object named '" + name + "'");
}

}  // namespace mugshot::sim
