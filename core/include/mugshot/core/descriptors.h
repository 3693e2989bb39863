// Per-object descriptors: VFH, plane-frame geometry and colour histograms.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/descriptor.h"
#include "mugshot/core/status.h"

namespace mugshot {

enum class ColorSpace {
  kRgb,  // R, G, B each normalised to [0, 1) and histogrammed.
  // Lighting-robust: r = R/(R+G+B), g = G/(R+G+B), and intensity
  // (R+G+B)/3, so a global brightness change moves only one block.
  kChromaticity,
};

// Descriptor settings. They are recorded in the model database: views
// computed with different settings must not be mixed (see Fingerprint()).
struct DescriptorOptions {
  // Voxel leaf applied to the cluster before normals and VFH (0 = none).
  float voxel_leaf_m = 0.005f;
  // Radius of the normal-estimation neighbourhood.
  float normal_radius_m = 0.015f;
  // pcl::VFHEstimation options (PCL defaults: normalize_bins true,
  // normalize_distances false, size_component false).
  bool vfh_normalize_bins = true;
  bool vfh_normalize_distances = false;
  bool vfh_size_component = false;
  // Added to every VFH bin before renormalising to sum 1 so that KL and
  // Bhattacharyya stay finite.
  float vfh_epsilon = 1e-6f;
  int color_bins = 16;
  ColorSpace color_space = ColorSpace::kRgb;

  // Canonical JSON of every field above; equal strings mean compatible views.
  std::string Fingerprint() const;
};

// Computes all descriptors of one object cluster.
// plane: the supporting plane (see segmentation.h) if known; without it,
// geometry uses "up" = camera -y and the lowest point as the base, and
// Geometry::plane_known is false.
// NaN points are dropped first. Errors: kInvalidArgument when fewer than
// kMinClusterPoints finite points remain or the plane is degenerate.
// Thread-safe: one set of PCL estimators per call.
inline constexpr int kMinClusterPoints = 30;
StatusOr<ViewDescriptor> ComputeDescriptors(
    const Cloud& cluster, const std::optional<Eigen::Vector4f>& plane,
    const DescriptorOptions& options);

// VFH of a cluster with the caller's normals (one per point, same order),
// viewpoint at the origin. renormalize=false returns PCL's raw histogram;
// true applies epsilon smoothing and scales to sum 1.
StatusOr<std::vector<float>> ComputeVfh(
    const Cloud& cluster, const pcl::PointCloud<pcl::Normal>& normals,
    const DescriptorOptions& options, bool renormalize);

// Geometry in the plane frame (see descriptor.h). Requires a non-empty,
// finite cloud.
Geometry ComputeGeometry(const Cloud& cluster,
                         const std::optional<Eigen::Vector4f>& plane);

// 3 * bins histogram, each block summing to 1. Empty cloud -> all-zero.
std::vector<float> ComputeColorHistogram(const Cloud& cluster, int bins,
                                         ColorSpace space);

}  // namespace mugshot
