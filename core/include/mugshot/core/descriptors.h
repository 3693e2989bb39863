// Per-object descriptors: VFH, plane-frame geometry and colour histograms.
#pragma once

#include <Eigen/Core>
#include <functional>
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
//
// VFH. mugshot computes the Viewpoint Feature Histogram as published (Rusu
// et al., IROS 2010) and as PCL computed it for its VFH tutorial, not with
// PCL 1.13's pcl::VFHEstimation, which departs from it in three ways (read
// from pcl/features/impl/vfh.hpp 1.13 and confirmed against the
// vfh-kitchen reference descriptors, see descriptors_test.cc):
//  1. f2 and f3 are cosines in [-1, 1] but are binned with f1's [-pi, pi]
//     mapping, so only bins 15..29 of their 45 are ever used.
//  2. The viewpoint direction is normalised as a 4-vector whose w is -1
//     (compute3DCentroid sets w = 1), which scales every viewpoint cosine by
//     1/sqrt(1 + range^2): the same view gives a different histogram at
//     0.7 m and at 1.5 m.
//  3. normalize_distances divides by |centroid - farthest point| computed
//     with the same stray w, i.e. by ~sqrt(1 + d_max^2) instead of d_max.
//  PCL 1.13 also swaps the pair (centroid, point) PFH-style, which the
//  published VFH does not. Our implementation agrees with the reference
//  data bin for bin on f1, f2, f3 and the viewpoint block.
// PCL 1.13 defaults: normalize_bins true, normalize_distances false,
// size_component false, use_given_normal false, use_given_centroid false.
// Ours differ on purpose:
//  - vfh_size_component = true: the published VFH (and the reference data)
//    fills the 45-bin shape-distribution block; without it those bins are
//    constant and carry nothing.
//  - vfh_normalize_distances = false (PCL's default too): the block holds
//    centimetre bins of each point's distance from the centroid, so VFH
//    sees size as well as shape. Distances over the farthest point's make
//    the block scale-invariant, and the VFH stage then cannot tell apart
//    the sizes of one shape that the service exists to separate (measured
//    on vfh-kitchen by KitchenRecognitionTest.DescriptorOptionSweep, and
//    on the wrgbd look-alikes, docs/EVALUATION.md). The tutorial data
//    normalised by a bounding-box corner, which is not roll-invariant.
//  - normalize_bins stays true (each block sums to ~100, as PCL does);
//    after renormalisation it only matters for renormalize=false.
//  Centroid and mean normal are always computed from the cloud (PCL's
//  use_given_centroid / use_given_normal = false); the mean normal is not
//  re-normalised, as in the published descriptor.
struct DescriptorOptions {
  // Voxel leaf applied to the cluster before normals and VFH (0 = none).
  float voxel_leaf_m = 0.005f;
  // Radius of the normal-estimation neighbourhood.
  float normal_radius_m = 0.015f;
  // The normals' neighbourhood (metres, finite, >= 0): the cluster thinned
  // to the centroids of voxels of this leaf; 0 = every point; equal to
  // voxel_leaf_m = the points the VFH is computed on, at no extra cost. At
  // 5 mm a 1.5 cm neighbourhood holds ~30 centroids instead of ~150 points
  // (why, and what it did to accuracy: docs/PERFORMANCE.md, "Normals from
  // the voxel centroids"). It is part of Fingerprint(): a database made with
  // another value needs `mugshotd --reindex`.
  float normal_support_leaf_m = 0.005f;
  // VFH options with PCL's meaning (see above for the defaults).
  bool vfh_normalize_bins = true;
  bool vfh_normalize_distances = false;
  bool vfh_size_component = true;
  // Added to every VFH bin before renormalising to sum 1 so that KL and
  // Bhattacharyya stay finite: v_i = (h_i + eps) / sum(h + eps), where h is
  // the raw histogram scaled to sum 1 first, so eps is a fraction of the
  // total mass whatever normalize_bins and the point count are.
  float vfh_epsilon = 1e-6f;
  int color_bins = 16;
  // Chromaticity by default: the light on an object changes with the
  // camera's elevation and the room (a real apple is 20 % brighter seen
  // from 60 degrees than from 30), and in RGB that moves all three blocks,
  // in chromaticity only the intensity one.
  ColorSpace color_space = ColorSpace::kChromaticity;

  // Canonical JSON of every field above; equal strings mean compatible views.
  std::string Fingerprint() const;

  // Polled in ComputeDescriptors' long loops (the voxel centroids and the
  // normals) on the calling thread; once it returns true the call stops
  // with kDeadlineExceeded. Empty = never cancelled. Not part of
  // Fingerprint(): it changes when a call ends, never its result.
  std::function<bool()> cancelled;
};

// Computes all descriptors of one object cluster.
// plane: the supporting plane (see segmentation.h) if known; without it,
// geometry uses "up" = camera -y and the lowest point as the base, and
// Geometry::plane_known is false.
// NaN points are dropped first. Errors: kInvalidArgument when fewer than
// kMinClusterPoints finite points remain, the plane is degenerate, an option
// is out of range, or no point has enough neighbours for a normal. If the
// voxel grid leaves fewer than kMinClusterPoints points, the VFH uses every
// point instead, or an even stride of kMaxDenseFallbackPoints of them when
// there are more (a degenerate cloud: coincident points cost O(n^2) in the
// normals' neighbourhoods otherwise). Normals come from the neighbourhood
// that normal_support_leaf_m selects, oriented to the origin. color is empty
// when every point is black (r = g = b = 0), which is how colourless
// (XYZ-only) clouds arrive.
// Thread-safe: one set of PCL estimators per call.
inline constexpr int kMinClusterPoints = 30;
inline constexpr std::size_t kMaxDenseFallbackPoints = 2048;
StatusOr<ViewDescriptor> ComputeDescriptors(
    const Cloud& cluster, const std::optional<Eigen::Vector4f>& plane,
    const DescriptorOptions& options);

// Geometry in the plane frame (see descriptor.h). NaN points are skipped;
// an empty cloud gives all zeros. A degenerate plane (zero or non-finite
// normal) is treated as no plane. Height and extents are the envelope of the
// points (max height, minimum-area rectangle of the projected convex hull),
// so sensor noise inflates them by roughly 3 sigma per side; without a plane
// "up" is camera -y and the base is the lowest point.
Geometry ComputeGeometry(const Cloud& cluster,
                         const std::optional<Eigen::Vector4f>& plane);

// 3 * bins histogram, each block summing to 1. Empty cloud -> all-zero.
std::vector<float> ComputeColorHistogram(const Cloud& cluster, int bins,
                                         ColorSpace space);

}  // namespace mugshot
