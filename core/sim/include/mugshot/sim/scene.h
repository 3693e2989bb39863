// Random table-top scenes: a room (floor, optional wall and clutter), a table
// and objects standing upright on it, seen from a random viewpoint.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mugshot/core/status.h"
#include "mugshot/sim/mesh.h"
#include "mugshot/sim/render.h"
#include "mugshot/sim/sensor.h"

namespace mugshot::sim {

// Ranges the generator draws from (uniformly). Metres and degrees.
struct SceneOptions {
  bool wall = true;     // a wall behind the table, seen from the camera
  bool clutter = true;  // boxes on the floor beyond the table
  // Table: a box from the floor to its top; the top is the supporting plane.
  float table_length_min_m = 0.9f, table_length_max_m = 1.4f;  // along x
  float table_width_min_m = 0.6f, table_width_max_m = 0.9f;    // along y
  float table_height_min_m = 0.70f, table_height_max_m = 0.78f;
  // Camera: distance from the table-top centre, elevation above the table
  // plane, any azimuth; it looks at the table-top centre plus a jitter.
  float camera_distance_min_m = 0.6f, camera_distance_max_m = 1.4f;
  float camera_elevation_min_deg = 20.0f, camera_elevation_max_deg = 65.0f;
  float look_at_jitter_m = 0.03f;
  // Objects stand within this half-size of the table-top centre (and always
  // on the top, 1 cm from its edges): small for single objects so every view
  // sees the object whole, larger for multi-object scenes.
  float single_object_region_m = 0.06f;
  float multi_object_region_m = 0.22f;
  // Minimum gap between the footprint circles of two objects.
  float object_gap_m = 0.015f;
};

// What to put on the table.
struct ObjectRequest {
  std::string label;
  std::shared_ptr<const Mesh> mesh;  // object convention (see mesh.h)
  bool distractor = false;           // not a database object
  float scale = 1.0f;                // uniform scale applied on placement
};

// Ground truth of one placed object. The table frame has its origin at the
// centre of the table top, z up, x along the table length; the object's base
// centre sits at (position.x, position.y, 0) rotated by yaw about z.
struct PlacedObject {
  std::string label;
  bool distractor = false;
  int32_t instance_id = kFirstObject;
  Eigen::Vector2f position_m = Eigen::Vector2f::Zero();
  float yaw_rad = 0.0f;
  float scale = 1.0f;
  float height_m = 0.0f;            // after scaling
  float footprint_radius_m = 0.0f;  // after scaling
  Eigen::Isometry3f table_from_object = Eigen::Isometry3f::Identity();
};

// A generated scene plus its ground truth. The world frame is the table
// frame shifted down to the floor: world = table + (0, 0, table height).
struct GeneratedScene {
  Scene scene;
  std::vector<PlacedObject> objects;
  Eigen::Vector3f table_size_m = Eigen::Vector3f::Zero();  // length, width, height
  // The current view (SampleView changes these and scene.world_from_camera).
  float camera_distance_m = 0.0f;
  float camera_elevation_deg = 0.0f;
  float camera_azimuth_deg = 0.0f;

  // The table-top plane in the camera frame: n.x + d = 0, |n| = 1, d > 0
  // (the sensor is above the table, on the positive side).
  Eigen::Vector4f TablePlaneInCamera() const;
  // camera_from_object for objects[i] (unscaled rigid pose).
  Eigen::Isometry3f CameraFromObject(size_t i) const;
};

// Builds a scene with `objects` placed without overlap at random yaw, then
// draws a view (SampleView). Everything comes from `seed`.
// Errors: kInvalidArgument (no objects, null/invalid mesh, bad ranges,
// non-positive scale); kResourceExhausted if the objects cannot be placed
// without overlap in the allowed region after many attempts.
StatusOr<GeneratedScene> GenerateScene(
    const std::vector<ObjectRequest>& objects, const SceneOptions& options,
    const SensorModel& sensor, uint64_t seed);

// Draws a new camera pose and (if sensor.randomize_lighting) new lighting for
// an existing scene, keeping the layout. Deterministic in `seed`.
void SampleView(GeneratedScene& scene, const SceneOptions& options,
                const SensorModel& sensor, uint64_t seed);

// Camera pose looking from `eye` at `target` in a z-up world, with image x to
// the right and y down; eye == target or a vertical view direction falls back
// to a fixed horizontal reference.
Eigen::Isometry3f LookAt(const Eigen::Vector3f& eye,
                         const Eigen::Vector3f& target);

}  // namespace mugshot::sim
