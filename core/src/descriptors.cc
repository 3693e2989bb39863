// ComputeDescriptors (descriptors.h): the cluster's finite points, voxel
// sampled, their normals and VFH (normals.cc, vfh.cc), its geometry
// (geometry.cc) and colour (color_histogram.cc); and the descriptor
// settings' fingerprint.
#include "mugshot/core/descriptors.h"

#include <pcl/common/common.h>
#include <pcl/filters/voxel_grid.h>

#include <Eigen/Core>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "cancel.h"
#include "descriptor_common.h"
#include "normals.h"
#include "vfh.h"
#include "voxel_centroids.h"

namespace mugshot {
namespace internal {

Cloud::Ptr FiniteCopy(const Cloud& in) {
  auto out = std::make_shared<Cloud>();
  out->reserve(in.size());
  for (const auto& p : in) {
    if (IsFinite(p)) out->push_back(p);
  }
  out->width = static_cast<std::uint32_t>(out->size());
  out->height = 1;
  out->is_dense = true;
  return out;
}

std::optional<Eigen::Vector4d> NormalisePlane(const Eigen::Vector4f& plane) {
  const Eigen::Vector4d p = plane.cast<double>();
  if (!p.allFinite()) return std::nullopt;
  const double norm = p.head<3>().norm();
  if (norm < 1e-9) return std::nullopt;
  Eigen::Vector4d out = p / norm;
  // segmentation.h promises d > 0; a caller handing in the opposite sign
  // means the same plane, and "above" must still point at the sensor.
  if (out[3] < 0.0) out = -out;
  return out;
}

}  // namespace internal

namespace {

// Bumped whenever the descriptor computation changes in a way that makes
// stored views incomparable with new ones although the options are equal.
// FingerprintTest.DescriptorsOfASeededClusterMatchTheirVersionsGolden holds
// the output of each version (tests/core/golden) and fails when the output
// changes while the version does not.
constexpr int kDescriptorVersion = 2;

// A float as the shortest decimal that reads back to it, so that 0.005f is
// written "0.005" rather than 0.004999999888241291 in the fingerprint.
double ShortestDouble(float v) {
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof(buf), v);
  *res.ptr = '\0';
  return std::strtod(buf, nullptr);
}

// The option and plane checks of ComputeDescriptors, in its order.
Status CheckArguments(const std::optional<Eigen::Vector4f>& plane,
                      const DescriptorOptions& options) {
  if (!std::isfinite(options.voxel_leaf_m) || options.voxel_leaf_m < 0.0f) {
    return InvalidArgumentError("voxel_leaf_m must be finite and >= 0");
  }
  if (!std::isfinite(options.normal_radius_m) ||
      options.normal_radius_m <= 0.0f) {
    return InvalidArgumentError("normal_radius_m must be finite and > 0");
  }
  if (!std::isfinite(options.normal_support_leaf_m) ||
      options.normal_support_leaf_m < 0.0f) {
    return InvalidArgumentError(
        "normal_support_leaf_m must be finite and >= 0");
  }
  if (options.color_bins <= 0 || options.color_bins > 256) {
    return InvalidArgumentError("color_bins must be in [1, 256]");
  }
  if (plane && !internal::NormalisePlane(*plane)) {
    return InvalidArgumentError("degenerate plane coefficients");
  }
  return OkStatus();
}

}  // namespace

std::string DescriptorOptions::Fingerprint() const {
  // nlohmann::json keeps object keys sorted, which makes the dump canonical.
  nlohmann::json j;
  j["descriptor_version"] = kDescriptorVersion;
  j["voxel_leaf_m"] = ShortestDouble(voxel_leaf_m);
  j["normal_radius_m"] = ShortestDouble(normal_radius_m);
  j["normal_support_leaf_m"] = ShortestDouble(normal_support_leaf_m);
  j["vfh_normalize_bins"] = vfh_normalize_bins;
  j["vfh_normalize_distances"] = vfh_normalize_distances;
  j["vfh_size_component"] = vfh_size_component;
  j["vfh_epsilon"] = ShortestDouble(vfh_epsilon);
  j["color_bins"] = color_bins;
  j["color_space"] =
      color_space == ColorSpace::kChromaticity ? "chromaticity" : "rgb";
  return j.dump();
}

StatusOr<ViewDescriptor> ComputeDescriptors(
    const Cloud& cluster, const std::optional<Eigen::Vector4f>& plane,
    const DescriptorOptions& options) {
  MUGSHOT_RETURN_IF_ERROR(CheckArguments(plane, options));
  Cloud::Ptr finite = internal::FiniteCopy(cluster);
  if (finite->size() < static_cast<std::size_t>(kMinClusterPoints)) {
    return InvalidArgumentError(
        "cluster has " + std::to_string(finite->size()) +
        " finite points, need at least " + std::to_string(kMinClusterPoints));
  }

  ViewDescriptor d;
  d.num_points = static_cast<std::int32_t>(finite->size());
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : *finite) centroid += Eigen::Vector3d(p.x, p.y, p.z);
  centroid /= static_cast<double>(finite->size());
  d.range_m = static_cast<float>(centroid.norm());

  try {
    const internal::ScopedCancel cancel(options.cancelled);
    Cloud::Ptr sampled = finite;
    // Every point, or the stride of a degenerate cloud (below).
    Cloud::Ptr surface = finite;
    if (options.voxel_leaf_m > 0.0f) {
      // PCL's VoxelGrid, the fallback below, would convert the out-of-range
      // voxel index of such a cloud to int; no depth sensor returns it.
      Eigen::Vector4f lo, hi;
      pcl::getMinMax3D(*finite, lo, hi);
      if (!internal::VoxelIndicesFit(lo.head<3>(), hi.head<3>(),
                                     options.voxel_leaf_m)) {
        return InvalidArgumentError(
            "cluster points lie too far from the sensor to voxelise at " +
            std::to_string(options.voxel_leaf_m) + " m (farthest " +
            std::to_string(std::max(lo.head<3>().cwiseAbs().maxCoeff(),
                                    hi.head<3>().cwiseAbs().maxCoeff())) +
            " m along an axis)");
      }
      auto down = std::make_shared<Cloud>();
      if (!internal::VoxelCentroids(*finite, options.voxel_leaf_m,
                                    down.get())) {
        pcl::VoxelGrid<Point> grid;
        grid.setInputCloud(finite);
        grid.setLeafSize(options.voxel_leaf_m, options.voxel_leaf_m,
                         options.voxel_leaf_m);
        grid.filter(*down);
      }
      // A small, distant object can collapse to a handful of voxels; its
      // descriptor is then better computed from every point than from
      // almost none. A cloud that many points fill so few voxels is
      // degenerate (coincident points, a wire), and every point would
      // neighbour every other: an even stride of at most
      // kMaxDenseFallbackPoints keeps the normals' cost bounded.
      if (down->size() >= static_cast<std::size_t>(kMinClusterPoints)) {
        sampled = down;
      } else if (finite->size() > kMaxDenseFallbackPoints) {
        auto strided = std::make_shared<Cloud>();
        strided->reserve(kMaxDenseFallbackPoints);
        const double step = static_cast<double>(finite->size()) /
                            static_cast<double>(kMaxDenseFallbackPoints);
        for (std::size_t i = 0; i < kMaxDenseFallbackPoints; ++i) {
          strided->push_back((*finite)[static_cast<std::size_t>(
              static_cast<double>(i) * step)]);
        }
        sampled = surface = strided;
      }
    }

    // Normals of the sampled points, oriented towards the viewpoint (as
    // NormalEstimation flips them).
    // The normals' neighbourhood: every point, or the centroids of voxels
    // of normal_support_leaf_m (the sampled cloud itself when the leaves
    // agree). Every point as well when that leaves too few points, or, for
    // a leaf of its own, when the box needs more voxels than VoxelCentroids
    // indexes (PCL's VoxelGrid would then keep every point too).
    Cloud::Ptr support = surface;
    if (options.normal_support_leaf_m > 0.0f) {
      if (options.normal_support_leaf_m == options.voxel_leaf_m) {
        if (sampled != surface) support = sampled;
      } else {
        auto thin = std::make_shared<Cloud>();
        if (internal::VoxelCentroids(*surface, options.normal_support_leaf_m,
                                     thin.get()) &&
            thin->size() >= static_cast<std::size_t>(kMinClusterPoints)) {
          support = thin;
        }
      }
    }
    // About three leaves per cell on a thinned surface, within r/2..2r
    // (see GridNormals in normals.cc).
    const float cells_per_radius =
        support == surface
            ? 2.0f
            : std::clamp(options.normal_radius_m /
                             (3.0f * options.normal_support_leaf_m),
                         0.5f, 2.0f);
    pcl::PointCloud<pcl::Normal> normals;
    internal::RadiusNormals(sampled, support, options.normal_radius_m, &normals,
                            cells_per_radius);

    auto vfh =
        internal::ComputeVfh(*sampled, normals, options, /*renormalize=*/true);
    if (!vfh.ok()) {
      if (vfh.status().code() == StatusCode::kInvalidArgument) {
        return InvalidArgumentError("cluster too sparse for normal_radius_m: " +
                                    vfh.status().message());
      }
      return vfh.status();
    }
    d.vfh = std::move(vfh).value();
  } catch (const internal::Cancelled&) {
    return Status(StatusCode::kDeadlineExceeded,
                  "descriptors cancelled (deadline passed)");
  } catch (const std::exception& e) {
    return InternalError(std::string("descriptors: PCL threw: ") + e.what());
  }

  d.geometry = ComputeGeometry(*finite, plane);

  // PointXYZRGB cannot say "no colour"; clouds loaded from XYZ-only files
  // come back all black (r = g = b = 0), which no real object produces.
  const bool has_colour =
      std::any_of(finite->begin(), finite->end(),
                  [](const Point& p) { return p.r || p.g || p.b; });
  if (has_colour) {
    d.color =
        ComputeColorHistogram(*finite, options.color_bins, options.color_space);
  }
  return d;
}

}  // namespace mugshot
