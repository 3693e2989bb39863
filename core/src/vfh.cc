// The Viewpoint Feature Histogram (vfh.h): the centroid's pair features
// with every point and the viewpoint cosines, binned in PCL's
// VFHSignature308 layout.
#include "vfh.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <numeric>
#include <string>

#include "descriptor_common.h"

namespace mugshot {
namespace internal {
namespace {

// Pair features of Rusu et al. between the centroid frame (p1, n1) and a
// point (p2, n2), as PCL computed them when VFH was published: the Darboux
// frame always sits at the centroid (no swap of the pair, which PCL later
// added for PFH's symmetric pairs), n1 is used as given.
bool CentroidPairFeatures(const Eigen::Vector3f& p1, const Eigen::Vector3f& n1,
                          const Eigen::Vector3f& p2, const Eigen::Vector3f& n2,
                          float& f1, float& f2, float& f3, float& f4) {
  const Eigen::Vector3f dp = p2 - p1;
  f4 = dp.norm();
  if (f4 == 0.0f) return false;
  f3 = n1.dot(dp) / f4;
  Eigen::Vector3f v = dp.cross(n1);
  const float v_norm = v.norm();
  if (v_norm == 0.0f) return false;
  v /= v_norm;
  const Eigen::Vector3f w = n1.cross(v);
  f2 = v.dot(n2);
  f1 = std::atan2(w.dot(n2), n1.dot(n2));
  return true;
}

int Bin(float unit_value, int bins) {
  // NaN cannot reach here (inputs are finite); clamp the closed upper end.
  // Truncation, not floor: they differ only below 0, which clamps to bin 0
  // either way.
  const int i = static_cast<int>(static_cast<float>(bins) * unit_value);
  return std::clamp(i, 0, bins - 1);
}

// The Viewpoint Feature Histogram of Rusu et al. (IROS 2010) in PCL's
// VFHSignature308 layout: f1, f2, f3, distance (45 bins each), viewpoint
// (128). Written out rather than taken from pcl::VFHEstimation because the
// PCL 1.13 estimator departs from the published descriptor (see
// descriptors.h); this one reproduces the VFH-tutorial reference data.
// points/normals: finite, same size >= 2.
std::vector<float> OriginalVfh(const Cloud& points,
                               const pcl::PointCloud<pcl::Normal>& normals,
                               const DescriptorOptions& options) {
  constexpr int kAngleBins = 45, kDistanceBins = 45, kViewBins = 128;
  const std::size_t n = points.size();
  Eigen::Vector3d c_sum = Eigen::Vector3d::Zero(), n_sum = c_sum;
  for (std::size_t i = 0; i < n; ++i) {
    c_sum += points[i].getVector3fMap().cast<double>();
    n_sum += normals[i].getNormalVector3fMap().cast<double>();
  }
  const Eigen::Vector3f centroid =
      (c_sum / static_cast<double>(n)).cast<float>();
  // The mean normal is deliberately not re-normalised: the published VFH
  // scales f3 by its length (a flatness cue), and the reference data has it.
  const Eigen::Vector3f centroid_normal =
      (n_sum / static_cast<double>(n)).cast<float>();

  double distance_scale = 1.0;
  if (options.vfh_normalize_distances) {
    // The farthest point rather than a bounding-box corner: VFH is invariant
    // to roll about the view axis, an axis-aligned box is not.
    float max_d = 0.0f;
    for (const auto& p : points) {
      max_d = std::max(max_d, (p.getVector3fMap() - centroid).norm());
    }
    distance_scale = max_d > 0.0f ? max_d : 1.0;
  }

  std::vector<float> h(kVfhBins, 0.0f);
  float* f1_hist = h.data();
  float* f2_hist = f1_hist + kAngleBins;
  float* f3_hist = f2_hist + kAngleBins;
  float* f4_hist = f3_hist + kAngleBins;
  float* vp_hist = f4_hist + kDistanceBins;

  const float pair_incr =
      options.vfh_normalize_bins ? 100.0f / static_cast<float>(n - 1) : 1.0f;
  for (std::size_t i = 0; i < n; ++i) {
    float f1, f2, f3, f4;
    if (!CentroidPairFeatures(
            centroid, centroid_normal, points[i].getVector3fMap(),
            normals[i].getNormalVector3fMap(), f1, f2, f3, f4)) {
      continue;
    }
    // f1 is an angle in [-pi, pi]; f2 and f3 are cosines in [-1, 1].
    f1_hist[Bin(static_cast<float>((f1 + M_PI) / (2.0 * M_PI)), kAngleBins)] +=
        pair_incr;
    f2_hist[Bin((f2 + 1.0f) * 0.5f, kAngleBins)] += pair_incr;
    f3_hist[Bin((f3 + 1.0f) * 0.5f, kAngleBins)] += pair_incr;
    if (options.vfh_size_component) {
      const int bin =
          options.vfh_normalize_distances
              ? Bin(static_cast<float>(f4 / distance_scale), kDistanceBins)
              // Centimetre bins of the absolute distance, as PCL does.
              : std::clamp(static_cast<int>(std::lround(f4 * 100.0f)), 0,
                           kDistanceBins - 1);
      f4_hist[bin] += pair_incr;
    }
  }

  // Viewpoint component: cosine between each normal and the direction from
  // the centroid to the sensor (origin). A 3-vector on purpose: PCL 1.13
  // normalises a 4-vector whose w is -1, which shrinks the cosine by
  // 1/sqrt(1 + range^2) and makes the histogram depend on the range.
  const Eigen::Vector3f to_viewpoint = (-centroid).normalized();
  const float vp_incr =
      options.vfh_normalize_bins ? 100.0f / static_cast<float>(n) : 1.0f;
  for (std::size_t i = 0; i < n; ++i) {
    const float alpha =
        (normals[i].getNormalVector3fMap().dot(to_viewpoint) + 1.0f) * 0.5f;
    vp_hist[Bin(alpha, kViewBins)] += vp_incr;
  }
  return h;
}

}  // namespace

StatusOr<std::vector<float>> ComputeVfh(
    const Cloud& cluster, const pcl::PointCloud<pcl::Normal>& normals,
    const DescriptorOptions& options, bool renormalize) {
  if (normals.size() != cluster.size()) {
    return InvalidArgumentError("VFH: " + std::to_string(normals.size()) +
                                " normals for " +
                                std::to_string(cluster.size()) + " points");
  }
  if (!std::isfinite(options.vfh_epsilon) || options.vfh_epsilon < 0.0f) {
    return InvalidArgumentError("VFH: vfh_epsilon must be finite and >= 0");
  }
  // Points without a usable normal (too few neighbours) carry no shape
  // information; dropping them also keeps NaN out of the bin arithmetic.
  auto points = std::make_shared<Cloud>();
  auto point_normals = std::make_shared<pcl::PointCloud<pcl::Normal>>();
  points->reserve(cluster.size());
  point_normals->reserve(cluster.size());
  for (std::size_t i = 0; i < cluster.size(); ++i) {
    if (!IsFinite(cluster[i]) || !IsFinite(normals[i])) continue;
    points->push_back(cluster[i]);
    point_normals->push_back(normals[i]);
  }
  if (points->size() < 3) {
    return InvalidArgumentError(
        "VFH: fewer than 3 points with a finite position and normal");
  }
  points->width = point_normals->width =
      static_cast<std::uint32_t>(points->size());
  points->height = point_normals->height = 1;
  points->is_dense = point_normals->is_dense = true;

  std::vector<float> out = OriginalVfh(*points, *point_normals, options);
  if (!renormalize) return out;

  // Scale to unit mass first so that epsilon means the same fraction of the
  // histogram whatever normalize_bins and the point count are.
  const double mass = std::accumulate(out.begin(), out.end(), 0.0);
  if (!(mass > 0.0)) return InternalError("VFH: empty histogram");
  const double eps = options.vfh_epsilon;
  const double total = 1.0 + eps * kVfhBins;
  for (float& v : out) {
    v = static_cast<float>((v / mass + eps) / total);
  }
  return out;
}

}  // namespace internal
}  // namespace mugshot
