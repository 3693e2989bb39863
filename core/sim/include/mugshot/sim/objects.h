// Procedural meshes: primitives, the paper's seven objects and distractors.
// All returned meshes follow the object convention of mesh.h (z up, base on
// z = 0, vertical axis through the origin), in metres. Pure functions;
// thread-safe.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "mugshot/core/status.h"
#include "mugshot/sim/mesh.h"

namespace mugshot::sim {

struct NamedMesh {
  std::string name;
  Mesh mesh;
};

// Axis-aligned box centred on the origin with the given full edge lengths,
// each face split into a grid of cells no larger than `max_cell_m` (so large
// boxes such as a room's floor stay well conditioned after near clipping).
Mesh MakeBox(const Eigen::Vector3f& size, const Eigen::Vector3f& color,
             float max_cell_m = 0.1f);

// Rectangle in the z = 0 plane, centred on the origin, split into cells.
Mesh MakeQuadGrid(float size_x, float size_y, float max_cell_m,
                  const Eigen::Vector3f& color);

// Ellipsoid centred on the origin with semi-axes `radii`.
Mesh MakeEllipsoid(const Eigen::Vector3f& radii, const Eigen::Vector3f& color,
                   int slices = 24, int stacks = 16);

// Surface of revolution about z of a profile polyline of (radius, z) points.
Mesh MakeLathe(const std::vector<Eigen::Vector2f>& profile,
               const Eigen::Vector3f& color, int segments = 48);

// The paper's seven objects, in this order:
//   "mug_tiny", "mug_medium", "mug_big"  - one plain mug scaled uniformly to
//                                          65 / 95 / 120 mm height;
//   "robot_mug_white", "robot_mug_red"   - identical geometry (bulged,
//                                          waisted body, D-shaped handle,
//                                          102 mm), different body colour;
//   "cow_mug"                            - near the big mug's size and shape
//                                          (118 mm), white with black patches;
//   "teddy_bear"                         - brown ellipsoid bear, ~190 mm.
// Deterministic: every call returns identical meshes.
std::vector<NamedMesh> PaperObjects();

// Objects that are not in any database: "box", "bottle", "bowl".
std::vector<NamedMesh> DistractorObjects();

// Looks `name` up in PaperObjects() then DistractorObjects().
// Errors: kNotFound.
StatusOr<Mesh> ObjectByName(const std::string& name);

}  // namespace mugshot::sim
