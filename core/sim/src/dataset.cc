#include "mugshot/sim/dataset.h"

#include <pcl/io/pcd_io.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <system_error>
#include <vector>

#include "mugshot/sim/objects.h"
#include "mugshot/sim/render.h"
#include "random.h"

namespace mugshot::sim {
namespace {

using nlohmann::json;

json Matrix(const Eigen::Matrix4f& m) {
  json rows = json::array();
  for (int r = 0; r < 4; ++r) {
    rows.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
  }
  return rows;
}

json Vec(const Eigen::Vector3f& v) { return {v.x(), v.y(), v.z()}; }

json SensorJson(const SensorModel& s) {
  return {
      {"min_range_m", s.min_range_m},
      {"max_range_m", s.max_range_m},
      {"axial_noise_base_m", s.axial_noise_base_m},
      {"axial_noise_quadratic_m", s.axial_noise_quadratic_m},
      {"axial_noise_reference_m", s.axial_noise_reference_m},
      {"disparity_step_px", s.disparity_step_px},
      {"baseline_m", s.baseline_m},
      {"lateral_jitter_px", s.lateral_jitter_px},
      {"max_incidence_deg", s.max_incidence_deg},
      {"depth_edge_band_px", s.depth_edge_band_px},
      {"depth_edge_jump_m", s.depth_edge_jump_m},
      {"depth_edge_jump_rel", s.depth_edge_jump_rel},
      {"dropout_probability", s.dropout_probability},
      {"color_noise_sigma", s.color_noise_sigma},
      {"randomize_lighting", s.randomize_lighting},
  };
}

bool IsMeshPath(const std::string& s) {
  std::string ext = std::filesystem::path(s).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".ply" || ext == ".obj";
}

Status ValidateSpec(const DatasetSpec& spec) {
  if (spec.objects.empty()) return InvalidArgumentError("no objects in the spec");
  if (spec.views_per_object < 1 || spec.views_per_object > 1000000) {
    return InvalidArgumentError("views_per_object must be in [1, 10^6]");
  }
  if (spec.objects_per_scene < 1 || spec.objects_per_scene > 4) {
    return InvalidArgumentError("objects_per_scene must be in [1, 4]");
  }
  if (spec.views_per_scene < 1 || spec.views_per_scene > 10000) {
    return InvalidArgumentError("views_per_scene must be in [1, 10^4]");
  }
  if (spec.scenes < 0 || spec.scenes > 1000000) {
    return InvalidArgumentError("scenes must be in [0, 10^6]");
  }
  if (spec.distractors < 0 || spec.distractors > 4) {
    return InvalidArgumentError("distractors must be in [0, 4]");
  }
  const Intrinsics& in = spec.sensor.intrinsics;
  if (in.width <= 0 || in.height <= 0 || in.width > 16384 || in.height > 16384) {
    return InvalidArgumentError("bad image size");
  }
  return OkStatus();
}

Status WriteFileAtomically(const std::filesystem::path& path,
                           const std::string& data) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) return InternalError("cannot create " + tmp.string());
    f.write(data.data(), static_cast<std::streamsize>(data.size()));
    if (!f) return InternalError("cannot write " + tmp.string());
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return InternalError("cannot rename " + tmp.string() + ": " + ec.message());
  return OkStatus();
}

}  // namespace

std::vector<int32_t> EncodeRle(const std::vector<int32_t>& sorted) {
  std::vector<int32_t> rle;
  size_t i = 0;
  while (i < sorted.size()) {
    size_t j = i + 1;
    while (j < sorted.size() && sorted[j] == sorted[j - 1] + 1) ++j;
    rle.push_back(sorted[i]);
    rle.push_back(static_cast<int32_t>(j - i));
    i = j;
  }
  return rle;
}

std::vector<int32_t> DecodeRle(const std::vector<int32_t>& rle) {
  std::vector<int32_t> out;
  for (size_t i = 0; i + 1 < rle.size(); i += 2) {
    for (int32_t k = 0; k < rle[i + 1]; ++k) out.push_back(rle[i] + k);
  }
  return out;
}

StatusOr<std::vector<ObjectRequest>> ResolveObjects(
    const std::vector<std::string>& names) {
  std::vector<ObjectRequest> out;
  std::set<std::string> seen;
  auto add = [&](const std::string& label, Mesh mesh) -> Status {
    if (!seen.insert(label).second) {
      return InvalidArgumentError("object '" + label + "' listed twice");
    }
    const float h = mesh.MaxCorner().z() - mesh.MinCorner().z();
    if (!(h > 0.005f) || !(h < 1.0f)) {
      return InvalidArgumentError("object '" + label + "' is " +
                                  std::to_string(h) +
                                  " m tall; meshes must be in metres, z up");
    }
    ObjectRequest r;
    r.label = label;
    r.mesh = std::make_shared<const Mesh>(std::move(mesh));
    out.push_back(std::move(r));
    return OkStatus();
  };
  for (const auto& name : names) {
    if (name == "paper") {
      for (auto& o : PaperObjects()) {
        MUGSHOT_RETURN_IF_ERROR(add(o.name, std::move(o.mesh)));
      }
    } else if (IsMeshPath(name)) {
      StatusOr<Mesh> mesh = LoadMesh(name);
      if (!mesh.ok()) {
        return InvalidArgumentError("cannot load object mesh: " +
                                    mesh.status().ToString());
      }
      NormalizeToBase(*mesh);
      MUGSHOT_RETURN_IF_ERROR(
          add(std::filesystem::path(name).stem().string(), std::move(*mesh)));
    } else {
      StatusOr<Mesh> mesh = ObjectByName(name);
      if (!mesh.ok()) {
        return InvalidArgumentError(
            "unknown object '" + name +
            "' (want 'paper', a paper/distractor name, or a .ply/.obj path)");
      }
      MUGSHOT_RETURN_IF_ERROR(add(name, std::move(*mesh)));
    }
  }
  return out;
}

Status WriteDataset(const DatasetSpec& spec, const std::filesystem::path& out) {
  MUGSHOT_RETURN_IF_ERROR(ValidateSpec(spec));
  MUGSHOT_ASSIGN_OR_RETURN(std::vector<ObjectRequest> objects,
                           ResolveObjects(spec.objects));
  std::vector<ObjectRequest> distractors;
  for (auto& d : DistractorObjects()) {
    ObjectRequest r;
    r.label = "distractor:" + d.name;
    r.distractor = true;
    r.mesh = std::make_shared<const Mesh>(std::move(d.mesh));
    distractors.push_back(std::move(r));
  }

  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  if (ec) return InternalError("cannot create " + out.string() + ": " + ec.message());
  const std::filesystem::path manifest_path = out / "manifest.json";
  if (!spec.overwrite && std::filesystem::exists(manifest_path, ec)) {
    return AlreadyExistsError(manifest_path.string() +
                              " exists (set overwrite to replace the dataset)");
  }

  // The scene plan: which objects each scene shows.
  std::vector<std::vector<size_t>> plan;
  if (spec.objects_per_scene == 1) {
    for (size_t o = 0; o < objects.size(); ++o) {
      for (int v = 0; v < spec.views_per_object; ++v) plan.push_back({o});
    }
  } else {
    const int scenes = spec.scenes > 0 ? spec.scenes : spec.views_per_object;
    for (int s = 0; s < scenes; ++s) {
      internal::Rng rng(internal::MixSeed(spec.seed, 0x5C3E0000ull + s));
      size_t k = static_cast<size_t>(spec.objects_per_scene);
      if (spec.vary_objects_per_scene) k = 1 + rng.Index(k);
      k = std::min(k, objects.size());
      std::vector<size_t> pick(objects.size());
      for (size_t i = 0; i < pick.size(); ++i) pick[i] = i;
      for (size_t i = 0; i < k; ++i) {
        std::swap(pick[i], pick[i + rng.Index(pick.size() - i)]);
      }
      pick.resize(k);
      plan.push_back(pick);
    }
  }
  const int views = spec.objects_per_scene == 1 ? 1 : spec.views_per_scene;

  json manifest;
  manifest["format"] = "mugshot-sim/1";
  manifest["seed"] = spec.seed;
  const Intrinsics& in = spec.sensor.intrinsics;
  manifest["intrinsics"] = {{"width", in.width}, {"height", in.height},
                            {"fx", in.fx},       {"fy", in.fy},
                            {"cx", in.cx},       {"cy", in.cy}};
  manifest["sensor"] = SensorJson(spec.sensor);
  manifest["scene_options"] = {{"wall", spec.scene.wall},
                               {"clutter", spec.scene.clutter}};
  json objs = json::array();
  for (const auto& o : objects) {
    objs.push_back({{"name", o.label},
                    {"height_m", o.mesh->MaxCorner().z()},
                    {"footprint_radius_m", FootprintRadius(*o.mesh)},
                    {"vertices", o.mesh->vertices.size()},
                    {"faces", o.mesh->faces.size()}});
  }
  manifest["objects"] = objs;
  json frames = json::array();

  int frame_index = 0;
  for (size_t s = 0; s < plan.size(); ++s) {
    const uint64_t scene_seed = internal::MixSeed(spec.seed, 0x100000ull + s);
    internal::Rng rng(internal::MixSeed(scene_seed, 1));
    std::vector<ObjectRequest> requests;
    for (size_t i : plan[s]) requests.push_back(objects[i]);
    for (int d = 0; d < spec.distractors; ++d) {
      requests.push_back(distractors[rng.Index(distractors.size())]);
    }
    MUGSHOT_ASSIGN_OR_RETURN(
        GeneratedScene gs,
        GenerateScene(requests, spec.scene, spec.sensor, scene_seed));
    for (int w = 0; w < views; ++w) {
      if (w > 0) SampleView(gs, spec.scene, spec.sensor, internal::MixSeed(scene_seed, 1000 + w));
      const uint64_t render_seed = internal::MixSeed(scene_seed, 2000 + w);
      MUGSHOT_ASSIGN_OR_RETURN(Frame frame,
                               RenderScene(gs.scene, spec.sensor, render_seed));
      char name[32];
      std::snprintf(name, sizeof(name), "frame_%06d.pcd", frame_index);
      const std::filesystem::path pcd = out / name;
      int rc = -1;
      try {
        rc = spec.compress_pcd
                 ? pcl::io::savePCDFileBinaryCompressed(pcd.string(), *frame.cloud)
                 : pcl::io::savePCDFileBinary(pcd.string(), *frame.cloud);
      } catch (const std::exception& e) {
        return InternalError("writing " + pcd.string() + ": " + e.what());
      }
      if (rc != 0) return InternalError("cannot write " + pcd.string());

      std::vector<std::vector<int32_t>> pixels(gs.objects.size());
      int table_pixels = 0;
      for (size_t i = 0; i < frame.instance_ids.size(); ++i) {
        const int32_t id = frame.instance_ids[i];
        if (id == kTable) ++table_pixels;
        if (id >= kFirstObject && id - kFirstObject < static_cast<int32_t>(pixels.size())) {
          pixels[id - kFirstObject].push_back(static_cast<int32_t>(i));
        }
      }
      json fobjs = json::array();
      for (size_t i = 0; i < gs.objects.size(); ++i) {
        const PlacedObject& p = gs.objects[i];
        fobjs.push_back({{"label", p.label},
                         {"distractor", p.distractor},
                         {"instance_id", p.instance_id},
                         {"position_m", {p.position_m.x(), p.position_m.y()}},
                         {"yaw_rad", p.yaw_rad},
                         {"scale", p.scale},
                         {"height_m", p.height_m},
                         {"footprint_radius_m", p.footprint_radius_m},
                         {"camera_from_object", Matrix(gs.CameraFromObject(i).matrix())},
                         {"pixel_count", pixels[i].size()},
                         {"pixels_rle", EncodeRle(pixels[i])}});
      }
      const Eigen::Vector4f plane = gs.TablePlaneInCamera();
      const Lighting& l = gs.scene.lighting;
      frames.push_back(
          {{"file", name},
           {"scene", s},
           {"view", w},
           {"seed", render_seed},
           {"camera",
            {{"distance_m", gs.camera_distance_m},
             {"elevation_deg", gs.camera_elevation_deg},
             {"azimuth_deg", gs.camera_azimuth_deg},
             {"world_from_camera", Matrix(gs.scene.world_from_camera.matrix())}}},
           {"table",
            {{"size_m", Vec(gs.table_size_m)},
             {"plane", {plane.x(), plane.y(), plane.z(), plane.w()}},
             {"pixel_count", table_pixels}}},
           {"lighting",
            {{"direction_world", Vec(l.direction_world)},
             {"ambient", l.ambient},
             {"diffuse", l.diffuse},
             {"gain", l.gain},
             {"white_balance", Vec(l.white_balance)}}},
           {"objects", fobjs}});
      ++frame_index;
    }
  }
  manifest["frames"] = frames;
  std::string text;
  try {
    text = manifest.dump();
  } catch (const std::exception& e) {
    return InternalError(std::string("encoding manifest: ") + e.what());
  }
  text.push_back('\n');
  return WriteFileAtomically(manifest_path, text);
}

}  // namespace mugshot::sim
