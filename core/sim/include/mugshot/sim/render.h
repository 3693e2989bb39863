// The z-buffer renderer: a scene of meshes seen by a SensorModel becomes an
// organized XYZRGB cloud with per-pixel instance ids.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/status.h"
#include "mugshot/sim/mesh.h"
#include "mugshot/sim/sensor.h"

namespace mugshot::sim {

// Per-pixel ids in Frame::instance_ids.
inline constexpr int32_t kNoReturn = -1;    // NaN point
inline constexpr int32_t kBackground = 0;   // floor, wall, clutter
inline constexpr int32_t kTable = 1;        // the supporting table
inline constexpr int32_t kFirstObject = 2;  // scene object i has id 2 + i

// One mesh placed in the world. The mesh is shared, immutable, and must
// outlive nothing: the shared_ptr keeps it alive. world_from_mesh may scale.
struct MeshInstance {
  std::shared_ptr<const Mesh> mesh;
  Eigen::Affine3f world_from_mesh = Eigen::Affine3f::Identity();
  int32_t id = kBackground;
};

// What the renderer draws. world_from_camera maps camera coordinates (x
// right, y down, z forward, metres) to the world; any world convention works
// for the renderer itself (the scene generator uses z up).
struct Scene {
  std::vector<MeshInstance> instances;
  Eigen::Isometry3f world_from_camera = Eigen::Isometry3f::Identity();
  Lighting lighting;
};

// One rendered view. cloud is organized (intrinsics width x height, is_dense
// false), NaN where there is no return. instance_ids[v * width + u] is the id
// of the instance whose surface produced that point, kNoReturn exactly where
// the point is NaN.
struct Frame {
  Cloud::Ptr cloud;
  std::vector<int32_t> instance_ids;
};

// Renders `scene` through `sensor`. All randomness (noise, jitter, dropout)
// comes from `seed`: the same inputs give a byte-identical frame on every
// platform with IEEE floats (the generator draws from std::mt19937_64 bits
// with its own uniform/normal transforms).
// Errors: kInvalidArgument for bad intrinsics (non-positive size or focal
// length, more than 16384 pixels a side), a null or invalid mesh, or a
// non-finite pose. An empty scene renders an all-NaN frame.
// Cost: linear in triangles plus pixels (a few ms for a VGA frame of a table
// scene). Thread-safe: no shared state.
StatusOr<Frame> RenderScene(const Scene& scene, const SensorModel& sensor,
                            uint64_t seed);

}  // namespace mugshot::sim
