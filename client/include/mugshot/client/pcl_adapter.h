// OPTIONAL, header-only: turns a pcl::PointCloud<pcl::PointXYZRGB> into the
// client's CloudInput. Including it is what makes a program depend on PCL;
// mugshot::client itself never does. Link PCL's common library yourself.
//
//   * An organized cloud (height > 1) becomes an RgbdFrame: depth counts of
//     depth_unit_m, intrinsics fitted from the points by
//     wire::FrameFromOrganizedPoints. A cloud that is not a pinhole
//     projection (the fit fails) is sent as a packed cluster of its finite
//     points with kind kScene instead, when fallback_to_cluster is set.
//   * An unorganized cloud becomes a packed cluster of its finite points,
//     kind kAuto (the server tells scenes from single objects).
// Non-finite points (NaN/inf) are never sent. An empty result (no finite
// point) is kInvalidArgument. Thread-safe; the input is only read.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cmath>
#include <utility>

#include "mugshot/client/types.h"
#include "mugshot/core/status.h"
#include "mugshot/wire/codec.h"

namespace mugshot::client {

struct PclAdapterOptions {
  float depth_unit_m = 0.001f;  // organized clouds: 1 mm depth counts
  DepthEncoding depth_encoding = DepthEncoding::kRvl;
  ColorEncoding color_encoding = ColorEncoding::kJpeg;
  int jpeg_quality = 90;
  float quantum_m = 0.001f;  // unorganized clouds
  bool fallback_to_cluster = true;
  // Overrides the kind the adapter chooses (kAuto keeps its choice).
  CloudKind kind = CloudKind::kAuto;
};

// The finite points of `cloud` as a packed-cluster input.
inline ClusterInput ClusterFromPcl(const pcl::PointCloud<pcl::PointXYZRGB>& cloud,
                                   float quantum_m = 0.001f) {
  ClusterInput c;
  c.quantum_m = quantum_m;
  c.points.xyz.reserve(3 * cloud.size());
  c.points.rgb.reserve(3 * cloud.size());
  for (const pcl::PointXYZRGB& p : cloud.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      continue;
    }
    c.points.xyz.insert(c.points.xyz.end(), {p.x, p.y, p.z});
    c.points.rgb.insert(c.points.rgb.end(), {p.r, p.g, p.b});
  }
  return c;
}

inline StatusOr<CloudInput> CloudInputFromPcl(
    const pcl::PointCloud<pcl::PointXYZRGB>& cloud,
    const PclAdapterOptions& options = {}) {
  CloudInput input;
  if (cloud.isOrganized() && cloud.height > 1) {
    const size_t n = static_cast<size_t>(cloud.width) * cloud.height;
    std::vector<float> xyz(3 * n);
    std::vector<uint8_t> rgb(3 * n);
    for (size_t i = 0; i < n; ++i) {
      const pcl::PointXYZRGB& p = cloud.points[i];
      xyz[3 * i] = p.x;
      xyz[3 * i + 1] = p.y;
      xyz[3 * i + 2] = p.z;
      rgb[3 * i] = p.r;
      rgb[3 * i + 1] = p.g;
      rgb[3 * i + 2] = p.b;
    }
    StatusOr<wire::OrganizedFrame> frame = wire::FrameFromOrganizedPoints(
        xyz.data(), rgb.data(), cloud.width, cloud.height,
        options.depth_unit_m);
    if (frame.ok()) {
      RgbdInput f;
      f.depth = std::move(frame->depth);
      f.color = std::move(frame->color);
      f.intrinsics = frame->intrinsics;
      f.depth_unit_m = options.depth_unit_m;
      f.depth_encoding = options.depth_encoding;
      f.color_encoding = options.color_encoding;
      f.jpeg_quality = options.jpeg_quality;
      input.data = std::move(f);
      input.kind = options.kind == CloudKind::kAuto ? CloudKind::kScene
                                                    : options.kind;
      return input;
    }
    if (!options.fallback_to_cluster) return frame.status();
    // Organized but not a pinhole projection (e.g. a rectified stereo cloud
    // that was transformed): still a scene, sent as points.
    input.kind = options.kind == CloudKind::kAuto ? CloudKind::kScene
                                                  : options.kind;
  } else {
    input.kind = options.kind;
  }
  ClusterInput c = ClusterFromPcl(cloud, options.quantum_m);
  if (c.points.size() == 0) {
    return InvalidArgumentError("cloud has no finite points");
  }
  input.data = std::move(c);
  return input;
}

}  // namespace mugshot::client
