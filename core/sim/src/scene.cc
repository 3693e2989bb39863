#include "mugshot/sim/scene.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "mugshot/sim/objects.h"
#include "random.h"

namespace mugshot::sim {
namespace {

constexpr float kPi = 3.14159265358979f;
constexpr float kDeg = kPi / 180.0f;

float U(internal::Rng& rng, float lo, float hi) {
  return static_cast<float>(rng.Uniform(lo, hi));
}

Status CheckRange(float lo, float hi, const char* what) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi) {
    return InvalidArgumentError(std::string("bad range for ") + what);
  }
  return OkStatus();
}

Status ValidateOptions(const SceneOptions& o) {
  MUGSHOT_RETURN_IF_ERROR(CheckRange(o.table_length_min_m, o.table_length_max_m, "table length"));
  MUGSHOT_RETURN_IF_ERROR(CheckRange(o.table_width_min_m, o.table_width_max_m, "table width"));
  MUGSHOT_RETURN_IF_ERROR(CheckRange(o.table_height_min_m, o.table_height_max_m, "table height"));
  MUGSHOT_RETURN_IF_ERROR(CheckRange(o.camera_distance_min_m, o.camera_distance_max_m, "camera distance"));
  MUGSHOT_RETURN_IF_ERROR(CheckRange(o.camera_elevation_min_deg, o.camera_elevation_max_deg, "camera elevation"));
  if (o.table_length_min_m <= 0.1f || o.table_width_min_m <= 0.1f ||
      o.table_height_min_m <= 0.05f) {
    return InvalidArgumentError("table must be at least 10 cm wide and 5 cm high");
  }
  if (o.camera_distance_min_m <= 0.05f) {
    return InvalidArgumentError("camera distance must exceed 5 cm");
  }
  if (o.camera_elevation_min_deg <= 0.0f || o.camera_elevation_max_deg >= 90.0f) {
    return InvalidArgumentError("camera elevation must be in (0, 90) degrees");
  }
  if (!(o.single_object_region_m >= 0) || !(o.multi_object_region_m >= 0) ||
      !(o.object_gap_m >= 0) || !(o.look_at_jitter_m >= 0)) {
    return InvalidArgumentError("negative object region, gap or jitter");
  }
  return OkStatus();
}

// Two similar tones in a checker of `cell` metres: a tiled floor or a
// plastered wall with some texture for the colour channels.
Mesh TexturedGrid(float sx, float sy, float cell, const Eigen::Vector3f& a,
                  const Eigen::Vector3f& b) {
  Mesh m = MakeQuadGrid(sx, sy, cell, a);
  PaintFaces(m, [&](const Eigen::Vector3f& p) -> Eigen::Vector3f {
    const int i = static_cast<int>(std::floor(p.x() / cell));
    const int j = static_cast<int>(std::floor(p.y() / cell));
    return ((i + j) & 1) ? a : b;
  });
  return m;
}

std::shared_ptr<const Mesh> Share(Mesh m) {
  return std::make_shared<const Mesh>(std::move(m));
}

Eigen::Affine3f Pose(float x, float y, float z, float yaw = 0.0f) {
  return Eigen::Translation3f(x, y, z) *
         Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ());
}

}  // namespace

Eigen::Isometry3f LookAt(const Eigen::Vector3f& eye,
                         const Eigen::Vector3f& target) {
  Eigen::Vector3f f = target - eye;
  if (!(f.norm() > 1e-9f)) f = Eigen::Vector3f::UnitX();
  f.normalize();
  Eigen::Vector3f r = f.cross(Eigen::Vector3f::UnitZ());
  if (r.norm() < 1e-6f) r = f.cross(Eigen::Vector3f::UnitX());
  r.normalize();
  const Eigen::Vector3f d = f.cross(r);
  Eigen::Isometry3f pose = Eigen::Isometry3f::Identity();
  pose.linear().col(0) = r;
  pose.linear().col(1) = d;
  pose.linear().col(2) = f;
  pose.translation() = eye;
  return pose;
}

Eigen::Vector4f GeneratedScene::TablePlaneInCamera() const {
  const Eigen::Isometry3f cam_from_world = scene.world_from_camera.inverse();
  const Eigen::Vector3f n = cam_from_world.linear() * Eigen::Vector3f::UnitZ();
  const Eigen::Vector3f p =
      cam_from_world * Eigen::Vector3f(0.0f, 0.0f, table_size_m.z());
  Eigen::Vector4f plane(n.x(), n.y(), n.z(), -n.dot(p));
  if (plane.w() < 0) plane = -plane;
  return plane;
}

Eigen::Isometry3f GeneratedScene::CameraFromObject(size_t i) const {
  Eigen::Isometry3f world_from_table = Eigen::Isometry3f::Identity();
  world_from_table.translation() = Eigen::Vector3f(0, 0, table_size_m.z());
  return scene.world_from_camera.inverse() * world_from_table *
         objects[i].table_from_object;
}

void SampleView(GeneratedScene& gs, const SceneOptions& o,
                const SensorModel& sensor, uint64_t seed) {
  internal::Rng rng(internal::MixSeed(seed, 200));
  const float dist = U(rng, o.camera_distance_min_m, o.camera_distance_max_m);
  const float elev = U(rng, o.camera_elevation_min_deg, o.camera_elevation_max_deg);
  const float azim = U(rng, 0.0f, 360.0f);
  const float top = gs.table_size_m.z();
  const Eigen::Vector3f centre(0.0f, 0.0f, top);
  const Eigen::Vector3f target =
      centre + Eigen::Vector3f(U(rng, -o.look_at_jitter_m, o.look_at_jitter_m),
                               U(rng, -o.look_at_jitter_m, o.look_at_jitter_m),
                               0.04f);
  const Eigen::Vector3f eye =
      centre + dist * Eigen::Vector3f(std::cos(elev * kDeg) * std::cos(azim * kDeg),
                                      std::cos(elev * kDeg) * std::sin(azim * kDeg),
                                      std::sin(elev * kDeg));
  gs.scene.world_from_camera = LookAt(eye, target);
  gs.camera_distance_m = dist;
  gs.camera_elevation_deg = elev;
  gs.camera_azimuth_deg = azim;

  Lighting l;
  if (sensor.randomize_lighting) {
    const float le = U(rng, sensor.light_elevation_min_deg, sensor.light_elevation_max_deg);
    const float la = U(rng, 0.0f, 360.0f);
    l.direction_world = Eigen::Vector3f(std::cos(le * kDeg) * std::cos(la * kDeg),
                                        std::cos(le * kDeg) * std::sin(la * kDeg),
                                        std::sin(le * kDeg));
    l.ambient = U(rng, sensor.ambient_min, sensor.ambient_max);
    l.diffuse = 1.0f - l.ambient;
    l.gain = U(rng, sensor.gain_min, sensor.gain_max);
    for (int k = 0; k < 3; ++k) {
      l.white_balance[k] = std::exp(static_cast<float>(
          rng.Normal(0.0, sensor.white_balance_sigma)));
    }
  } else {
    l.ambient = sensor.ambient;
    l.diffuse = sensor.diffuse;
  }
  gs.scene.lighting = l;
}

StatusOr<GeneratedScene> GenerateScene(
    const std::vector<ObjectRequest>& objects, const SceneOptions& o,
    const SensorModel& sensor, uint64_t seed) {
  if (objects.empty()) return InvalidArgumentError("no objects to place");
  MUGSHOT_RETURN_IF_ERROR(ValidateOptions(o));
  for (const auto& r : objects) {
    if (!r.mesh) return InvalidArgumentError("object '" + r.label + "' has no mesh");
    if (!(r.scale > 0) || !std::isfinite(r.scale)) {
      return InvalidArgumentError("object '" + r.label + "' has a bad scale");
    }
    MUGSHOT_RETURN_IF_ERROR(r.mesh->Validate());
  }
  internal::Rng rng(internal::MixSeed(seed, 100));
  GeneratedScene gs;
  const float length = U(rng, o.table_length_min_m, o.table_length_max_m);
  const float width = U(rng, o.table_width_min_m, o.table_width_max_m);
  const float height = U(rng, o.table_height_min_m, o.table_height_max_m);
  gs.table_size_m = Eigen::Vector3f(length, width, height);

  // --- room --------------------------------------------------------------------
  static const Eigen::Vector3f kTableColors[] = {
      {0.55f, 0.40f, 0.25f}, {0.84f, 0.84f, 0.80f}, {0.45f, 0.45f, 0.47f},
      {0.35f, 0.23f, 0.14f}, {0.70f, 0.62f, 0.48f}};
  const Eigen::Vector3f table_color =
      kTableColors[rng.Index(5)] * U(rng, 0.9f, 1.1f);
  gs.scene.instances.push_back(
      {Share(MakeBox(gs.table_size_m, table_color, 0.1f)),
       Pose(0, 0, height / 2), kTable});

  const float floor_tone = U(rng, 0.3f, 0.7f);
  const Eigen::Vector3f floor_a = Eigen::Vector3f(0.95f, 0.9f, 0.8f) * floor_tone;
  gs.scene.instances.push_back(
      {Share(TexturedGrid(12.0f, 12.0f, 0.5f, floor_a, floor_a * 0.85f)),
       Pose(0, 0, 0), kBackground});

  const float room_x = U(rng, 1.7f, 2.6f), room_y = U(rng, 1.7f, 2.6f);
  if (o.wall) {
    const Eigen::Vector3f wall_color(U(rng, 0.6f, 0.95f), U(rng, 0.6f, 0.95f),
                                     U(rng, 0.6f, 0.95f));
    const Mesh wall_x = TexturedGrid(2.6f, 2 * room_y, 0.5f, wall_color,
                                     wall_color * 0.95f);
    const Mesh wall_y = TexturedGrid(2 * room_x, 2.6f, 0.5f, wall_color,
                                     wall_color * 0.95f);
    auto wx = Share(wall_x), wy = Share(wall_y);
    // Walls at x = +-room_x (grid spans z, y) and y = +-room_y (x, z).
    for (float s : {-1.0f, 1.0f}) {
      gs.scene.instances.push_back(
          {wx,
           Eigen::Translation3f(s * room_x, 0, 1.3f) *
               Eigen::AngleAxisf(kPi / 2, Eigen::Vector3f::UnitY()),
           kBackground});
      gs.scene.instances.push_back(
          {wy,
           Eigen::Translation3f(0, s * room_y, 1.3f) *
               Eigen::AngleAxisf(kPi / 2, Eigen::Vector3f::UnitX()),
           kBackground});
    }
  }
  if (o.clutter) {
    // Lower than the table top, so clutter never hides what stands on it.
    const int count = 2 + static_cast<int>(rng.Index(4));
    const float min_h = std::min(0.15f, 0.9f * height);
    const float max_h = std::min(0.6f, 0.9f * height);
    for (int i = 0; i < count; ++i) {
      const Eigen::Vector3f size(U(rng, 0.2f, 0.6f), U(rng, 0.2f, 0.6f),
                                 U(rng, min_h, max_h));
      const float ang = U(rng, 0.0f, 2 * kPi);
      const float lo = 0.5f * std::hypot(length, width) + 0.45f;
      const float hi = std::max(lo, std::min(room_x, room_y) - 0.35f);
      const float r = U(rng, lo, hi);
      const Eigen::Vector3f c(U(rng, 0.15f, 0.9f), U(rng, 0.15f, 0.9f),
                              U(rng, 0.15f, 0.9f));
      gs.scene.instances.push_back(
          {Share(MakeBox(size, c, 0.1f)),
           Pose(r * std::cos(ang), r * std::sin(ang), size.z() / 2,
                U(rng, 0.0f, kPi)),
           kBackground});
    }
  }

  // --- objects -----------------------------------------------------------------
  const float region = objects.size() == 1 ? o.single_object_region_m
                                           : o.multi_object_region_m;
  std::vector<PlacedObject> placed;
  bool ok = false;
  for (int attempt = 0; attempt < 50 && !ok; ++attempt) {
    placed.clear();
    ok = true;
    for (size_t i = 0; i < objects.size() && ok; ++i) {
      const auto& req = objects[i];
      const float radius = FootprintRadius(*req.mesh) * req.scale;
      const float hx = std::min(region, length / 2 - radius - 0.01f);
      const float hy = std::min(region, width / 2 - radius - 0.01f);
      if (hx < 0 || hy < 0) {
        return ResourceExhaustedError("object '" + req.label +
                                      "' does not fit on the table");
      }
      bool found = false;
      for (int t = 0; t < 200 && !found; ++t) {
        const Eigen::Vector2f pos(U(rng, -hx, hx), U(rng, -hy, hy));
        found = true;
        for (const auto& other : placed) {
          if ((pos - other.position_m).norm() <
              radius + other.footprint_radius_m + o.object_gap_m) {
            found = false;
            break;
          }
        }
        if (found) {
          PlacedObject p;
          p.label = req.label;
          p.distractor = req.distractor;
          p.instance_id = kFirstObject + static_cast<int32_t>(i);
          p.position_m = pos;
          p.yaw_rad = U(rng, 0.0f, 2 * kPi);
          p.scale = req.scale;
          p.height_m = req.mesh->MaxCorner().z() * req.scale;
          p.footprint_radius_m = radius;
          p.table_from_object = Eigen::Isometry3f::Identity();
          p.table_from_object.translation() = Eigen::Vector3f(pos.x(), pos.y(), 0);
          p.table_from_object.linear() =
              Eigen::AngleAxisf(p.yaw_rad, Eigen::Vector3f::UnitZ()).toRotationMatrix();
          placed.push_back(p);
        }
      }
      ok = found;
    }
  }
  if (!ok) {
    return ResourceExhaustedError("cannot place " + std::to_string(objects.size()) +
                                  " objects on the table without overlap");
  }
  for (size_t i = 0; i < placed.size(); ++i) {
    const auto& p = placed[i];
    Eigen::Affine3f pose = Pose(p.position_m.x(), p.position_m.y(), height, p.yaw_rad) *
                           Eigen::Scaling(p.scale);
    gs.scene.instances.push_back({objects[i].mesh, pose, p.instance_id});
  }
  gs.objects = std::move(placed);
  SampleView(gs, o, sensor, internal::MixSeed(seed, 101));
  return gs;
}

}  // namespace mugshot::sim
