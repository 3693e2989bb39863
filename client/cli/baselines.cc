// The plain recognisers of `mugshot eval` (baselines.h): PCL's VFH on PCL's
// normals, the colour histogram, and their chi2 distance.
#include "baselines.h"

#include <pcl/features/normal_3d.h>
#include <pcl/features/vfh.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <variant>

namespace mugshot::cli {

BaselineFeatures ComputeBaselineFeatures(const client::CloudInput& input) {
  BaselineFeatures f;
  const auto* cluster = std::get_if<client::ClusterInput>(&input.data);
  if (cluster == nullptr || cluster->points.size() < 3) return f;
  const wire::Points& pts = cluster->points;
  const std::size_t n = pts.size();

  std::vector<double> counts(3 * kBaselineColorBins, 0.0);
  bool any_colour = false;
  for (std::size_t i = 0; i < n && pts.rgb.size() == 3 * n; ++i) {
    for (int c = 0; c < 3; ++c) {
      const int v = pts.rgb[3 * i + c];
      any_colour = any_colour || v != 0;
      counts[c * kBaselineColorBins + v * kBaselineColorBins / 256] += 1.0;
    }
  }
  if (any_colour) {
    f.color.resize(counts.size());
    for (std::size_t i = 0; i < counts.size(); ++i) {
      f.color[i] = static_cast<float>(counts[i] / double(n));
    }
  }

  auto cloud = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  cloud->reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    cloud->push_back({pts.xyz[3 * i], pts.xyz[3 * i + 1], pts.xyz[3 * i + 2]});
  }
  auto tree = std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>();
  auto normals = std::make_shared<pcl::PointCloud<pcl::Normal>>();
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(cloud);
  ne.setSearchMethod(tree);
  ne.setRadiusSearch(kBaselineNormalRadiusM);
  ne.compute(*normals);
  // VFHEstimation wants every normal finite.
  auto kept = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  auto kept_normals = std::make_shared<pcl::PointCloud<pcl::Normal>>();
  for (std::size_t i = 0; i < n; ++i) {
    const pcl::Normal& nm = (*normals)[i];
    if (!std::isfinite(nm.normal_x) || !std::isfinite(nm.normal_y) ||
        !std::isfinite(nm.normal_z)) {
      continue;
    }
    kept->push_back((*cloud)[i]);
    kept_normals->push_back(nm);
  }
  if (kept->size() < 3) return f;
  pcl::VFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::VFHSignature308> vfh;
  vfh.setInputCloud(kept);
  vfh.setInputNormals(kept_normals);
  vfh.setSearchMethod(
      std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>());
  pcl::PointCloud<pcl::VFHSignature308> sig;
  vfh.compute(sig);
  if (sig.size() == 1) {
    f.pcl_vfh.assign(sig[0].histogram, sig[0].histogram + 308);
  }
  return f;
}

double ChiSquare(const std::vector<float>& a, const std::vector<float>& b) {
  double d = 0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) {
    const double s = double(a[i]) + b[i];
    if (s > 0) d += (double(a[i]) - b[i]) * (double(a[i]) - b[i]) / s;
  }
  return d;
}

}  // namespace mugshot::cli
