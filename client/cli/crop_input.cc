#include "crop_input.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>

#include "image_io.h"

namespace mugshot::cli {
namespace {

constexpr const char kCropSuffix[] = "_crop.png";
constexpr std::size_t kCropSuffixLen = sizeof(kCropSuffix) - 1;

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return s;
}

// "x0,y0" as two non-negative integers, nothing else but whitespace.
StatusOr<std::pair<int, int>> ReadLoc(const std::string& path) {
  std::ifstream in(path);
  if (!in) return InvalidArgumentError(path + ": cannot be read");
  std::string text((std::istreambuf_iterator<char>(in)),
                   std::istreambuf_iterator<char>());
  if (text.size() > 64) return InvalidArgumentError(path + ": not an x,y line");
  std::istringstream s(text);
  long x = -1, y = -1;
  char comma = 0;
  if (!(s >> x >> comma >> y) || comma != ',' || !(s >> std::ws).eof() ||
      x < 0 || y < 0 || x > 65535 || y > 65535) {
    return InvalidArgumentError(path + ": expected \"x0,y0\" (the crop's "
                                       "top-left pixel), got '" +
                                text + "'");
  }
  return std::pair<int, int>(static_cast<int>(x), static_cast<int>(y));
}

}  // namespace

bool IsCropFile(const std::string& path) {
  const std::string name = Lower(path.substr(path.find_last_of('/') + 1));
  return name.size() > kCropSuffixLen &&
         name.compare(name.size() - kCropSuffixLen, kCropSuffixLen,
                      kCropSuffix) == 0;
}

StatusOr<client::CloudInput> LoadCropView(
    const std::string& crop_path, const wire::Intrinsics& intrinsics,
    const client::PclAdapterOptions& options) {
  if (!IsCropFile(crop_path)) {
    return InvalidArgumentError("not a <view>_crop.png file");
  }
  const std::string stem = crop_path.substr(0, crop_path.size() - kCropSuffixLen);
  const std::string depth_path = stem + "_depthcrop.png";
  const std::string mask_path = stem + "_maskcrop.png";
  const std::string loc_path = stem + "_loc.txt";
  StatusOr<wire::ColorImage> color = ReadColorImage(crop_path);
  if (!color.ok()) return InvalidArgumentError(color.status().message());
  StatusOr<wire::DepthImage> depth = ReadDepthImage(depth_path);
  if (!depth.ok()) {
    return InvalidArgumentError(depth_path + ": " + depth.status().message());
  }
  StatusOr<std::pair<int, int>> loc = ReadLoc(loc_path);
  if (!loc.ok()) return loc.status();
  const uint32_t w = depth->width, h = depth->height;
  if (color->width != w || color->height != h) {
    return InvalidArgumentError(
        "colour crop is " + std::to_string(color->width) + "x" +
        std::to_string(color->height) + " but " + depth_path + " is " +
        std::to_string(w) + "x" + std::to_string(h));
  }
  const auto [x0, y0] = *loc;
  client::CloudInput in;
  if (options.kind == client::CloudKind::kScene) {
    client::RgbdInput f;
    f.depth = std::move(*depth);
    f.color = std::move(*color);
    // The crop is a window of the full frame: the principal point moves.
    f.intrinsics = {intrinsics.fx, intrinsics.fy, intrinsics.cx - float(x0),
                    intrinsics.cy - float(y0)};
    f.depth_unit_m = options.depth_unit_m;
    f.depth_encoding = options.depth_encoding;
    f.color_encoding = options.color_encoding;
    f.jpeg_quality = options.jpeg_quality;
    in.data = std::move(f);
    in.kind = client::CloudKind::kScene;
    return in;
  }
  StatusOr<wire::ColorImage> mask = ReadColorImage(mask_path);
  if (!mask.ok()) {
    return InvalidArgumentError(mask_path + ": " + mask.status().message());
  }
  if (mask->width != w || mask->height != h) {
    return InvalidArgumentError(
        mask_path + " is " + std::to_string(mask->width) + "x" +
        std::to_string(mask->height) + " but the crop is " +
        std::to_string(w) + "x" + std::to_string(h));
  }
  client::ClusterInput c;
  c.quantum_m = options.quantum_m;
  for (uint32_t i = 0; i < h; ++i) {
    for (uint32_t j = 0; j < w; ++j) {
      const std::size_t p = std::size_t(i) * w + j;
      const uint16_t d = depth->data[p];
      // A grey mask arrives expanded to RGB: any channel set is the object.
      const uint8_t* m = &mask->rgb[3 * p];
      if (d == 0 || (m[0] | m[1] | m[2]) == 0) continue;
      const float z = float(d) * options.depth_unit_m;
      c.points.xyz.insert(
          c.points.xyz.end(),
          {(float(j) + float(x0) - intrinsics.cx) * z / intrinsics.fx,
           (float(i) + float(y0) - intrinsics.cy) * z / intrinsics.fy, z});
      const uint8_t* rgb = &color->rgb[3 * p];
      c.points.rgb.insert(c.points.rgb.end(), {rgb[0], rgb[1], rgb[2]});
    }
  }
  if (c.points.size() == 0) {
    return InvalidArgumentError(mask_path +
                                ": no masked pixel has a depth return");
  }
  in.data = std::move(c);
  in.kind = client::CloudKind::kCluster;
  return in;
}

}  // namespace mugshot::cli
