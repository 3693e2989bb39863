// The flags of the subcommands that send clouds and the check of their
// inputs (input_flags.h).
#include "input_flags.h"

#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

#include "command.h"
#include "input.h"

namespace mugshot::cli::internal {

namespace mc = mugshot::client;

void AddInputFlags(CLI::App* app, InputFlags* f, bool image_pairs) {
  app->add_option("--depth-encoding", f->depth_encoding,
                  "Depth codec on the wire: rvl|zstd (both lossless)")
      ->check(CLI::IsMember({"rvl", "zstd"}))
      ->capture_default_str();
  app->add_option("--color-encoding", f->color_encoding,
                  "Colour codec on the wire: jpeg|png|zstd|none")
      ->check(CLI::IsMember({"jpeg", "png", "zstd", "none"}))
      ->capture_default_str();
  app->add_option("--jpeg-quality", f->jpeg_quality, "JPEG quality, 1-100")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app->add_option("--quantum", f->quantum_m,
                  "Point quantum of packed clusters, metres")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--depth-unit", f->depth_unit_m,
                  "Metres per depth count, of --depth-image files and of the "
                  "depth sent for organized clouds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--kind", f->kind,
                  "How the server reads the input: auto|scene|cluster")
      ->check(CLI::IsMember({"auto", "scene", "cluster"}))
      ->capture_default_str();
  if (!image_pairs) return;
  app->add_option("--depth-image", f->depth_images,
                  "RGB-D input: 16-bit depth PNG/TIFF (repeatable)");
  app->add_option("--color-image", f->color_images,
                  "RGB-D input: registered colour PNG/TIFF/JPEG, one per "
                  "--depth-image (optional)");
  app->add_option("--intrinsics", f->intrinsics,
                  "RGB-D input: fx,fy,cx,cy in pixels (required with "
                  "--depth-image)");
}

mc::PclAdapterOptions AdapterOptions(const InputFlags& f) {
  mc::PclAdapterOptions o;
  o.depth_encoding = *mc::ParseDepthEncoding(f.depth_encoding);
  o.color_encoding = *mc::ParseColorEncoding(f.color_encoding);
  o.jpeg_quality = f.jpeg_quality;
  o.quantum_m = f.quantum_m;
  o.depth_unit_m = f.depth_unit_m;
  o.kind = f.kind == "scene"     ? mc::CloudKind::kScene
           : f.kind == "cluster" ? mc::CloudKind::kCluster
                                 : mc::CloudKind::kAuto;
  return o;
}

bool CollectInputs(const std::vector<std::string>& files, const InputFlags& f,
                   std::vector<InputSpec>* out,
                   mugshot::wire::Intrinsics* intrinsics) {
  for (const std::string& file : files) {
    const std::string err = ReadableError(file);
    if (!err.empty()) {
      PrintError(file, err);
      return false;
    }
    if (!mugshot::cli::IsCloudFile(file)) {
      PrintError(file,
                 "not a .pcd, .ply or <view>_crop.png file (use "
                 "--depth-image for RGB-D images)");
      return false;
    }
    out->push_back({file, "", false});
  }
  if (!f.depth_images.empty()) {
    if (f.intrinsics.empty()) {
      PrintError("--depth-image", "needs --intrinsics fx,fy,cx,cy");
      return false;
    }
    std::optional<mugshot::wire::Intrinsics> k =
        mugshot::cli::ParseIntrinsics(f.intrinsics);
    if (!k) {
      PrintError("--intrinsics", "expected fx,fy,cx,cy with fx, fy > 0, got '" +
                                     f.intrinsics + "'");
      return false;
    }
    *intrinsics = *k;
    if (!f.color_images.empty() &&
        f.color_images.size() != f.depth_images.size()) {
      PrintError("--color-image",
                 "give one per --depth-image (" +
                     std::to_string(f.depth_images.size()) + " depth, " +
                     std::to_string(f.color_images.size()) + " colour)");
      return false;
    }
    for (size_t i = 0; i < f.depth_images.size(); ++i) {
      std::string color = f.color_images.empty() ? "" : f.color_images[i];
      for (const std::string& path : {f.depth_images[i], color}) {
        if (path.empty()) continue;
        const std::string err = ReadableError(path);
        if (!err.empty()) {
          PrintError(path, err);
          return false;
        }
      }
      out->push_back({f.depth_images[i], color, true});
    }
  } else if (!f.color_images.empty() || !f.intrinsics.empty()) {
    PrintError("--color-image/--intrinsics", "need --depth-image");
    return false;
  }
  if (out->empty()) {
    PrintError("input", "no input: give FILE... or --depth-image");
    return false;
  }
  return true;
}

StatusOr<mc::CloudInput> LoadInput(const InputSpec& in,
                                   const mc::PclAdapterOptions& options,
                                   const mugshot::wire::Intrinsics& k) {
  if (in.is_pair) {
    return mugshot::cli::LoadRgbdPair(in.name, in.color, k, options);
  }
  StatusOr<mc::CloudInput> c = mugshot::cli::LoadCloudFile(in.name, options);
  if (!c.ok()) {
    return Status(c.status().code(), in.name + ": " + c.status().message());
  }
  return c;
}

}  // namespace mugshot::cli::internal
