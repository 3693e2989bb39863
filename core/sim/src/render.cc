// A scanline-free, bounding-box z-buffer rasteriser (edge functions in double
// so that near-clipped floor triangles spanning 10^5 pixels stay exact),
// followed by a per-pixel sensor pass. The ideal buffers are rendered first so
// that every effect can look at clean geometry (edge bands, incidence).
#include "mugshot/sim/render.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "random.h"

namespace mugshot::sim {

SensorModel SensorModel::Ideal() {
  SensorModel s;
  s.min_range_m = 0.01f;
  s.max_range_m = 100.0f;
  s.axial_noise_base_m = 0.0f;
  s.axial_noise_quadratic_m = 0.0f;
  s.disparity_step_px = 0.0f;
  s.lateral_jitter_px = 0.0f;
  s.max_incidence_deg = 90.0f;
  s.depth_edge_band_px = 0;
  s.dropout_probability = 0.0f;
  s.color_noise_sigma = 0.0f;
  s.randomize_lighting = false;
  return s;
}

std::vector<std::string> SensorModel::PresetNames() {
  return {"kinect", "ideal", "noisy", "qvga", "d435"};
}

StatusOr<SensorModel> SensorModel::Preset(std::string_view name) {
  SensorModel s;
  if (name == "kinect") return s;
  if (name == "ideal") return Ideal();
  if (name == "noisy") {
    s.axial_noise_base_m *= 2.5f;
    s.axial_noise_quadratic_m *= 2.5f;
    s.lateral_jitter_px = 1.0f;
    s.dropout_probability = 0.03f;
    s.depth_edge_band_px = 2;
    s.max_incidence_deg = 70.0f;
    s.color_noise_sigma = 0.045f;
    s.white_balance_sigma = 0.15f;
    s.gain_min = 0.6f;
    s.gain_max = 1.4f;
    return s;
  }
  if (name == "qvga") {
    s.intrinsics = {320, 240, 262.5f, 262.5f, 159.5f, 119.5f};
    return s;
  }
  if (name == "d435") {
    s.intrinsics = {848, 480, 430.0f, 430.0f, 423.5f, 239.5f};
    s.min_range_m = 0.2f;
    s.max_range_m = 6.0f;
    s.axial_noise_base_m = 0.001f;
    s.axial_noise_quadratic_m = 0.0045f;
    s.axial_noise_reference_m = 0.0f;
    s.disparity_step_px = 1.0f / 16.0f;
    s.baseline_m = 0.05f;
    s.lateral_jitter_px = 0.7f;
    s.max_incidence_deg = 80.0f;
    s.dropout_probability = 0.002f;
    s.color_noise_sigma = 0.02f;
    s.white_balance_sigma = 0.1f;
    s.ambient_min = 0.3f;
    s.ambient_max = 0.5f;
    return s;
  }
  std::string names;
  for (const std::string& n : PresetNames()) {
    names += names.empty() ? n : ", " + n;
  }
  return InvalidArgumentError("unknown sensor '" + std::string(name) +
                              "' (known: " + names + ")");
}

float SensorModel::AxialSigma(float z) const {
  const float dz = z - axial_noise_reference_m;
  return axial_noise_base_m + axial_noise_quadratic_m * dz * dz;
}

float SensorModel::DepthStep(float z) const {
  if (disparity_step_px <= 0.0f || baseline_m <= 0.0f) return 0.0f;
  return z * z * disparity_step_px / (intrinsics.fx * baseline_m);
}

namespace {

constexpr float kNearClip = 0.02f;
constexpr float kInf = std::numeric_limits<float>::infinity();

// A clipped-triangle vertex: camera position and barycentrics with respect to
// the original triangle (attributes are interpolated through these).
struct ClipVertex {
  Eigen::Vector3f p;
  Eigen::Vector3f bary;
};

struct Buffers {
  int width = 0, height = 0;
  std::vector<float> z;
  std::vector<int32_t> instance;  // index into scene.instances, -1 none
  std::vector<int32_t> face;
  std::vector<Eigen::Vector2f> bary;  // (b1, b2); b0 = 1 - b1 - b2
};

void RasteriseTriangle(const ClipVertex* v, const Intrinsics& in,
                       int32_t instance, int32_t face, Buffers& buf) {
  double sx[3], sy[3], iz[3];
  for (int k = 0; k < 3; ++k) {
    iz[k] = 1.0 / v[k].p.z();
    sx[k] = in.fx * v[k].p.x() * iz[k] + in.cx;
    sy[k] = in.fy * v[k].p.y() * iz[k] + in.cy;
  }
  const double area =
      (sx[1] - sx[0]) * (sy[2] - sy[0]) - (sy[1] - sy[0]) * (sx[2] - sx[0]);
  if (!(std::abs(area) > 1e-12)) return;
  const double min_x = std::min({sx[0], sx[1], sx[2]});
  const double max_x = std::max({sx[0], sx[1], sx[2]});
  const double min_y = std::min({sy[0], sy[1], sy[2]});
  const double max_y = std::max({sy[0], sy[1], sy[2]});
  const int x0 = static_cast<int>(std::max(0.0, std::ceil(min_x)));
  const int x1 = static_cast<int>(std::min<double>(buf.width - 1, std::floor(max_x)));
  const int y0 = static_cast<int>(std::max(0.0, std::ceil(min_y)));
  const int y1 = static_cast<int>(std::min<double>(buf.height - 1, std::floor(max_y)));
  if (x0 > x1 || y0 > y1) return;
  // Normalised edge functions l_k(x, y) = a_k x + b_k y + c_k (the screen
  // barycentric of vertex k).
  double a[3], b[3], c[3];
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    a[k] = (sy[i] - sy[j]) / area;
    b[k] = (sx[j] - sx[i]) / area;
    c[k] = (sx[i] * sy[j] - sx[j] * sy[i]) / area;
  }
  constexpr double kEps = -1e-9;
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const double l0 = a[0] * x + b[0] * y + c[0];
      const double l1 = a[1] * x + b[1] * y + c[1];
      const double l2 = a[2] * x + b[2] * y + c[2];
      if (l0 < kEps || l1 < kEps || l2 < kEps) continue;
      const double inv_z = l0 * iz[0] + l1 * iz[1] + l2 * iz[2];
      if (!(inv_z > 0)) continue;
      const float z = static_cast<float>(1.0 / inv_z);
      const size_t idx = static_cast<size_t>(y) * buf.width + x;
      if (!(z < buf.z[idx])) continue;
      // Perspective-correct weights of the clipped vertices.
      const double q0 = l0 * iz[0] / inv_z, q1 = l1 * iz[1] / inv_z,
                   q2 = l2 * iz[2] / inv_z;
      const Eigen::Vector3f bb = static_cast<float>(q0) * v[0].bary +
                                 static_cast<float>(q1) * v[1].bary +
                                 static_cast<float>(q2) * v[2].bary;
      buf.z[idx] = z;
      buf.instance[idx] = instance;
      buf.face[idx] = face;
      buf.bary[idx] = Eigen::Vector2f(bb.y(), bb.z());
    }
  }
}

// Clips against z >= kNearClip and rasterises the result as a fan.
void DrawTriangle(const Eigen::Vector3f& p0, const Eigen::Vector3f& p1,
                  const Eigen::Vector3f& p2, const Intrinsics& in,
                  int32_t instance, int32_t face, Buffers& buf) {
  const ClipVertex tri[3] = {{p0, Eigen::Vector3f(1, 0, 0)},
                             {p1, Eigen::Vector3f(0, 1, 0)},
                             {p2, Eigen::Vector3f(0, 0, 1)}};
  const bool in0 = p0.z() >= kNearClip, in1 = p1.z() >= kNearClip,
             in2 = p2.z() >= kNearClip;
  if (in0 && in1 && in2) {
    RasteriseTriangle(tri, in, instance, face, buf);
    return;
  }
  if (!in0 && !in1 && !in2) return;
  ClipVertex poly[4];
  int n = 0;
  for (int k = 0; k < 3; ++k) {
    const ClipVertex& s = tri[k];
    const ClipVertex& e = tri[(k + 1) % 3];
    const bool s_in = s.p.z() >= kNearClip, e_in = e.p.z() >= kNearClip;
    if (s_in) poly[n++] = s;
    if (s_in != e_in) {
      const float t = (kNearClip - s.p.z()) / (e.p.z() - s.p.z());
      ClipVertex m{s.p + t * (e.p - s.p), s.bary + t * (e.bary - s.bary)};
      m.p.z() = kNearClip;
      poly[n++] = m;
    }
  }
  for (int k = 1; k + 1 < n; ++k) {
    const ClipVertex fan[3] = {poly[0], poly[k], poly[k + 1]};
    RasteriseTriangle(fan, in, instance, face, buf);
  }
}

// Sampler for round(N(0, sigma)) with one uniform per draw.
class RoundedGaussian {
 public:
  explicit RoundedGaussian(float sigma) {
    if (!(sigma > 0)) return;
    const int kmax = static_cast<int>(std::ceil(5 * sigma + 0.5f));
    double total = 0;
    for (int k = -kmax; k <= kmax; ++k) {
      const double p = 0.5 * (std::erf((k + 0.5) / (sigma * std::sqrt(2.0))) -
                              std::erf((k - 0.5) / (sigma * std::sqrt(2.0))));
      total += p;
      cdf_.push_back(total);
      values_.push_back(k);
    }
    for (double& c : cdf_) c /= total;
  }
  bool active() const { return !cdf_.empty(); }
  int Draw(double u) const {
    for (size_t i = 0; i < cdf_.size(); ++i) {
      if (u < cdf_[i]) return values_[i];
    }
    return values_.back();
  }

 private:
  std::vector<double> cdf_;
  std::vector<int> values_;
};

Status ValidateInputs(const Scene& scene, const SensorModel& sensor) {
  const Intrinsics& in = sensor.intrinsics;
  if (in.width <= 0 || in.height <= 0 || in.width > 16384 || in.height > 16384) {
    return InvalidArgumentError("bad image size " + std::to_string(in.width) +
                                "x" + std::to_string(in.height));
  }
  if (!(in.fx > 0) || !(in.fy > 0) || !std::isfinite(in.fx) ||
      !std::isfinite(in.fy) || !std::isfinite(in.cx) || !std::isfinite(in.cy)) {
    return InvalidArgumentError("bad focal length or principal point");
  }
  if (!scene.world_from_camera.matrix().allFinite()) {
    return InvalidArgumentError("camera pose is not finite");
  }
  for (size_t i = 0; i < scene.instances.size(); ++i) {
    const auto& inst = scene.instances[i];
    if (!inst.mesh) {
      return InvalidArgumentError("instance " + std::to_string(i) +
                                  " has no mesh");
    }
    if (!inst.world_from_mesh.matrix().allFinite()) {
      return InvalidArgumentError("instance " + std::to_string(i) +
                                  " pose is not finite");
    }
    if (inst.id < 0) {
      return InvalidArgumentError("instance " + std::to_string(i) +
                                  " has a negative id");
    }
    MUGSHOT_RETURN_IF_ERROR(inst.mesh->Validate());
  }
  return OkStatus();
}

uint8_t ToByte(float c) {
  const float v = std::clamp(c, 0.0f, 1.0f) * 255.0f + 0.5f;
  return static_cast<uint8_t>(v);
}

}  // namespace

StatusOr<Frame> RenderScene(const Scene& scene, const SensorModel& sensor,
                            uint64_t seed) {
  MUGSHOT_RETURN_IF_ERROR(ValidateInputs(scene, sensor));
  const Intrinsics& in = sensor.intrinsics;
  const int W = in.width, H = in.height;
  const size_t N = static_cast<size_t>(W) * H;

  // Scratch reused per thread: fresh 10 MB of buffers per frame costs more
  // in page faults than the rasterisation itself.
  thread_local Buffers buf;
  buf.width = W;
  buf.height = H;
  buf.z.assign(N, kInf);
  buf.instance.assign(N, -1);
  buf.face.assign(N, -1);
  buf.bary.assign(N, Eigen::Vector2f::Zero());

  // --- ideal geometry --------------------------------------------------------
  const Eigen::Isometry3f camera_from_world = scene.world_from_camera.inverse();
  std::vector<std::vector<Eigen::Vector3f>> cam_vertices(scene.instances.size());
  for (size_t i = 0; i < scene.instances.size(); ++i) {
    const MeshInstance& inst = scene.instances[i];
    const Eigen::Affine3f cam_from_mesh = camera_from_world * inst.world_from_mesh;
    auto& cv = cam_vertices[i];
    cv.reserve(inst.mesh->vertices.size());
    for (const auto& v : inst.mesh->vertices) cv.push_back(cam_from_mesh * v);
    const auto& faces = inst.mesh->faces;
    for (size_t f = 0; f < faces.size(); ++f) {
      const auto& t = faces[f];
      DrawTriangle(cv[t[0]], cv[t[1]], cv[t[2]], in, static_cast<int32_t>(i),
                   static_cast<int32_t>(f), buf);
    }
  }

  // --- depth-edge band ---------------------------------------------------------
  std::vector<uint8_t> edge(N, 0);
  if (sensor.depth_edge_band_px > 0) {
    std::vector<uint8_t> seed_px(N, 0);
    auto jump = [&](size_t a, size_t b) {
      const float za = buf.z[a], zb = buf.z[b];
      if (za == kInf && zb == kInf) return false;
      const float zmin = std::min(za, zb);
      return std::abs(za - zb) >
             sensor.depth_edge_jump_m + sensor.depth_edge_jump_rel * zmin;
    };
    for (int v = 0; v < H; ++v) {
      for (int u = 0; u < W; ++u) {
        const size_t i = static_cast<size_t>(v) * W + u;
        if (u + 1 < W && jump(i, i + 1)) seed_px[i] = seed_px[i + 1] = 1;
        if (v + 1 < H && jump(i, i + W)) seed_px[i] = seed_px[i + W] = 1;
      }
    }
    const int r = sensor.depth_edge_band_px - 1;
    if (r == 0) {
      edge = std::move(seed_px);
    } else {
      // Separable Chebyshev dilation.
      std::vector<uint8_t> tmp(N, 0);
      for (int v = 0; v < H; ++v) {
        for (int u = 0; u < W; ++u) {
          if (!seed_px[static_cast<size_t>(v) * W + u]) continue;
          for (int du = std::max(0, u - r); du <= std::min(W - 1, u + r); ++du) {
            tmp[static_cast<size_t>(v) * W + du] = 1;
          }
        }
      }
      for (int v = 0; v < H; ++v) {
        for (int u = 0; u < W; ++u) {
          if (!tmp[static_cast<size_t>(v) * W + u]) continue;
          for (int dv = std::max(0, v - r); dv <= std::min(H - 1, v + r); ++dv) {
            edge[static_cast<size_t>(dv) * W + u] = 1;
          }
        }
      }
    }
  }

  // --- sensor pass ------------------------------------------------------------
  // One stream per effect so that, e.g., a colour change leaves the geometry
  // noise untouched and an effect switched off leaves the others unchanged.
  internal::Rng rng_lateral(internal::MixSeed(seed, 1));
  internal::Rng rng_dropout(internal::MixSeed(seed, 2));
  internal::Rng rng_axial(internal::MixSeed(seed, 3));
  internal::Rng rng_color(internal::MixSeed(seed, 4));
  const RoundedGaussian lateral(sensor.lateral_jitter_px);
  const float cos_max_incidence =
      sensor.max_incidence_deg >= 90.0f
          ? -1.0f
          : std::cos(sensor.max_incidence_deg * 3.14159265358979f / 180.0f);
  const float fb = in.fx * sensor.baseline_m;
  const bool quantise = sensor.disparity_step_px > 0 && sensor.baseline_m > 0;
  const Lighting& light = scene.lighting;
  Eigen::Vector3f light_cam = camera_from_world.linear() * light.direction_world;
  if (light_cam.norm() > 0) light_cam.normalize();
  const Eigen::Vector3f tint = light.gain * light.white_balance;

  Frame frame;
  frame.cloud.reset(new Cloud);
  Cloud& cloud = *frame.cloud;
  cloud.width = static_cast<uint32_t>(W);
  cloud.height = static_cast<uint32_t>(H);
  cloud.is_dense = false;
  cloud.points.resize(N);
  frame.instance_ids.assign(N, kNoReturn);
  const float nan = std::numeric_limits<float>::quiet_NaN();

  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const size_t idx = static_cast<size_t>(v) * W + u;
      Point& pt = cloud.points[idx];
      pt.x = pt.y = pt.z = nan;
      pt.rgba = 0;
      int su = u, sv = v;
      if (lateral.active()) {
        double a, b;
        rng_lateral.Uniform2(&a, &b);
        su = std::clamp(u + lateral.Draw(a), 0, W - 1);
        sv = std::clamp(v + lateral.Draw(b), 0, H - 1);
      }
      const size_t s = static_cast<size_t>(sv) * W + su;
      const int32_t inst_index = buf.instance[s];
      if (inst_index < 0 || edge[s]) continue;
      const float z_ideal = buf.z[s];
      if (z_ideal < sensor.min_range_m || z_ideal > sensor.max_range_m) continue;

      const MeshInstance& inst = scene.instances[inst_index];
      const Mesh& mesh = *inst.mesh;
      const auto& tri = mesh.faces[buf.face[s]];
      const auto& cv = cam_vertices[inst_index];
      Eigen::Vector3f n = (cv[tri[1]] - cv[tri[0]]).cross(cv[tri[2]] - cv[tri[0]]);
      const float n_len = n.norm();
      if (!(n_len > 0)) continue;
      n /= n_len;
      const Eigen::Vector3f ray =
          Eigen::Vector3f((su - in.cx) / in.fx, (sv - in.cy) / in.fy, 1.0f)
              .normalized();
      float cos_inc = n.dot(ray);
      if (cos_inc > 0) {  // two-sided: face the camera
        n = -n;
      } else {
        cos_inc = -cos_inc;
      }
      if (cos_inc < cos_max_incidence) continue;
      if (sensor.dropout_probability > 0 &&
          rng_dropout.Bernoulli(sensor.dropout_probability)) {
        continue;
      }
      float z = z_ideal;
      const float sigma = sensor.AxialSigma(z_ideal);
      if (sigma > 0) z += static_cast<float>(rng_axial.Normal()) * sigma;
      if (quantise) {
        if (!(z > 0)) continue;
        const float d = fb / z;
        const float dq = std::round(d / sensor.disparity_step_px) *
                         sensor.disparity_step_px;
        if (!(dq > 0)) continue;
        z = fb / dq;
      }
      if (!(z > 0) || !std::isfinite(z)) continue;
      pt.x = (u - in.cx) / in.fx * z;
      pt.y = (v - in.cy) / in.fy * z;
      pt.z = z;

      // Colour: albedo, Lambert shading, exposure and white balance, noise.
      Eigen::Vector3f albedo;
      if (!mesh.face_colors.empty()) {
        albedo = mesh.face_colors[buf.face[s]];
      } else if (!mesh.vertex_colors.empty()) {
        const Eigen::Vector2f& b = buf.bary[s];
        albedo = (1.0f - b.x() - b.y()) * mesh.vertex_colors[tri[0]] +
                 b.x() * mesh.vertex_colors[tri[1]] +
                 b.y() * mesh.vertex_colors[tri[2]];
      } else {
        albedo = mesh.base_color;
      }
      const float shade =
          light.ambient + light.diffuse * std::max(0.0f, n.dot(light_cam));
      Eigen::Vector3f rgb = albedo.cwiseProduct(tint) * shade;
      if (sensor.color_noise_sigma > 0) {
        for (int k = 0; k < 3; ++k) {
          rgb[k] += rng_color.FastNormal() * sensor.color_noise_sigma;
        }
      }
      pt.r = ToByte(rgb.x());
      pt.g = ToByte(rgb.y());
      pt.b = ToByte(rgb.z());
      pt.a = 255;
      frame.instance_ids[idx] = inst.id;
    }
  }
  return frame;
}

}  // namespace mugshot::sim
