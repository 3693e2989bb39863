// Reading an object crop of the Washington RGB-D layout (crop_input.h).
#include "crop_input.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>

#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>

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

// The plane the object stands on, from the crop's pixels outside the mask.
// RANSAC (PCL's, fixed seed) takes up to kMaxPlanes planes in turn, each
// from what the previous left; the first one that holds
// kMinPlaneShare of those pixels, has the object above it (its lowest 5 %
// of points no more than kBelowM under it) and under it (its lowest 2 %
// within kStandsOnM of it) is the support. A wall behind the object has it
// in front, not on top, and fails the last test.
constexpr int kMaxPlanes = 3;
constexpr std::size_t kMaxPlanePoints = 20000;
constexpr std::size_t kMinPlanePoints = 50;
constexpr double kMinPlaneShare = 0.2;
constexpr float kPlaneInlierM = 0.01f;
constexpr float kBelowM = 0.01f;
constexpr float kStandsOnM = 0.05f;

float Quantile(std::vector<float> v, double q) {
  const std::size_t k = std::min(v.size() - 1, std::size_t(q * v.size()));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

std::optional<std::array<float, 4>> SupportPlane(
    pcl::PointCloud<pcl::PointXYZ>::Ptr around, const wire::Points& object) {
  if (object.size() == 0) return std::nullopt;
  const std::size_t total = around->size();
  for (int attempt = 0; attempt < kMaxPlanes; ++attempt) {
    if (around->size() < kMinPlanePoints ||
        double(around->size()) < kMinPlaneShare * total) {
      return std::nullopt;
    }
    pcl::SACSegmentation<pcl::PointXYZ> sac;
    sac.setOptimizeCoefficients(true);
    sac.setModelType(pcl::SACMODEL_PLANE);
    sac.setMethodType(pcl::SAC_RANSAC);
    sac.setMaxIterations(200);
    sac.setDistanceThreshold(kPlaneInlierM);
    sac.setInputCloud(around);
    pcl::PointIndices inliers;
    pcl::ModelCoefficients coef;
    sac.segment(inliers, coef);
    if (inliers.indices.size() < kMinPlanePoints ||
        double(inliers.indices.size()) < kMinPlaneShare * total ||
        coef.values.size() != 4) {
      return std::nullopt;
    }
    std::array<float, 4> plane{coef.values[0], coef.values[1], coef.values[2],
                               coef.values[3]};
    const float norm = std::sqrt(plane[0] * plane[0] + plane[1] * plane[1] +
                                 plane[2] * plane[2]);
    if (!(norm > 0.0f) || !std::isfinite(norm)) return std::nullopt;
    // Oriented so that the sensor (the origin) is above: d > 0.
    const float sign = plane[3] < 0.0f ? -1.0f : 1.0f;
    for (float& c : plane) c *= sign / norm;
    std::vector<float> height(object.size());
    for (std::size_t i = 0; i < object.size(); ++i) {
      const float* p = &object.xyz[3 * i];
      height[i] = plane[0] * p[0] + plane[1] * p[1] + plane[2] * p[2] + plane[3];
    }
    if (Quantile(height, 0.05) >= -kBelowM &&
        Quantile(height, 0.02) <= kStandsOnM) {
      return plane;
    }
    // Try what this plane left.
    std::vector<char> in(around->size(), 0);
    for (int i : inliers.indices) in[static_cast<std::size_t>(i)] = 1;
    auto rest = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    for (std::size_t i = 0; i < around->size(); ++i) {
      if (!in[i]) rest->push_back((*around)[i]);
    }
    around = rest;
  }
  return std::nullopt;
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
  auto around = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  // Every step-th pixel outside the mask, so that the plane fit's cost is
  // bounded whatever the crop's size.
  const std::size_t step = std::max<std::size_t>(
      1, static_cast<std::size_t>(std::ceil(
             std::sqrt(double(w) * h / double(kMaxPlanePoints)))));
  for (uint32_t i = 0; i < h; ++i) {
    for (uint32_t j = 0; j < w; ++j) {
      const std::size_t p = std::size_t(i) * w + j;
      const uint16_t d = depth->data[p];
      if (d == 0) continue;
      const float z = float(d) * options.depth_unit_m;
      const float x = (float(j) + float(x0) - intrinsics.cx) * z / intrinsics.fx;
      const float y = (float(i) + float(y0) - intrinsics.cy) * z / intrinsics.fy;
      // A grey mask arrives expanded to RGB: any channel set is the object.
      const uint8_t* m = &mask->rgb[3 * p];
      if ((m[0] | m[1] | m[2]) == 0) {
        if (i % step == 0 && j % step == 0) around->push_back({x, y, z});
        continue;
      }
      c.points.xyz.insert(c.points.xyz.end(), {x, y, z});
      const uint8_t* rgb = &color->rgb[3 * p];
      c.points.rgb.insert(c.points.rgb.end(), {rgb[0], rgb[1], rgb[2]});
    }
  }
  if (c.points.size() == 0) {
    return InvalidArgumentError(mask_path +
                                ": no masked pixel has a depth return");
  }
  c.plane = SupportPlane(around, c.points);
  in.data = std::move(c);
  in.kind = client::CloudKind::kCluster;
  return in;
}

}  // namespace mugshot::cli
