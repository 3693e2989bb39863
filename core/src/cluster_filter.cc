#include "cluster_filter.h"

#include "cell_key.h"
#include "flying_pixels.h"

#include <Eigen/Core>

#include "mugshot/core/segmentation.h"
#include "union_find.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <tuple>
#include <memory>
#include <unordered_map>

namespace mugshot::internal {
namespace {

bool IsFinite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

struct Voxel {
  int64_t cell[3];
  double sum[3] = {0.0, 0.0, 0.0};
  int count = 0;
};

}  // namespace

ComponentLabels LabelComponents(const Cloud& cluster, float tolerance_m) {
  ComponentLabels out;
  out.label.assign(cluster.size(), -1);
  std::vector<int> finite;
  finite.reserve(cluster.size());
  for (std::size_t i = 0; i < cluster.size(); ++i) {
    if (IsFinite(cluster[i])) finite.push_back(static_cast<int>(i));
  }
  if (finite.empty()) return out;
  if (!std::isfinite(tolerance_m) || !(tolerance_m > 0.0f)) {
    for (int i : finite) out.label[i] = 0;
    out.points.push_back(static_cast<int>(finite.size()));
    return out;
  }
  const double leaf = 0.5 * tolerance_m;
  std::unordered_map<uint64_t, int> voxel_of_cell;
  voxel_of_cell.reserve(finite.size() / 4 + 16);
  std::vector<Voxel> voxels;
  std::vector<int> point_voxel(finite.size());
  for (std::size_t k = 0; k < finite.size(); ++k) {
    const Point& p = cluster[finite[k]];
    const int64_t c[3] = {static_cast<int64_t>(std::floor(p.x / leaf)),
                          static_cast<int64_t>(std::floor(p.y / leaf)),
                          static_cast<int64_t>(std::floor(p.z / leaf))};
    auto [it, added] = voxel_of_cell.emplace(PackCell(c[0], c[1], c[2]),
                                             static_cast<int>(voxels.size()));
    if (added) {
      Voxel v;
      for (int a = 0; a < 3; ++a) v.cell[a] = c[a];
      voxels.push_back(v);
    }
    Voxel& v = voxels[it->second];
    v.sum[0] += p.x;
    v.sum[1] += p.y;
    v.sum[2] += p.z;
    ++v.count;
    point_voxel[k] = it->second;
  }
  const int nv = static_cast<int>(voxels.size());
  std::vector<int> parent(nv);
  std::iota(parent.begin(), parent.end(), 0);
  const double tol2 = double(tolerance_m) * tolerance_m;
  auto centroid = [&](const Voxel& v, int a) { return v.sum[a] / v.count; };
  for (int i = 0; i < nv; ++i) {
    const Voxel& v = voxels[i];
    // Centroids within tolerance (two leaves) lie at most two cells apart;
    // half of the 5^3 - 1 offsets suffice, each pair is seen once.
    for (int dz = -2; dz <= 2; ++dz) {
      for (int dy = -2; dy <= 2; ++dy) {
        for (int dx = -2; dx <= 2; ++dx) {
          if (std::make_tuple(dz, dy, dx) <= std::make_tuple(0, 0, 0)) continue;
          auto it = voxel_of_cell.find(
              PackCell(v.cell[0] + dx, v.cell[1] + dy, v.cell[2] + dz));
          if (it == voxel_of_cell.end()) continue;
          const Voxel& w = voxels[it->second];
          double d2 = 0.0;
          for (int a = 0; a < 3; ++a) {
            const double d = centroid(v, a) - centroid(w, a);
            d2 += d * d;
          }
          if (d2 > tol2) continue;
          JoinLowerRoot(parent, i, it->second);
        }
      }
    }
  }
  // Components numbered in the order of their first point.
  std::vector<int> number(nv, -1);
  for (std::size_t k = 0; k < finite.size(); ++k) {
    const int r = FindRoot(parent, point_voxel[k]);
    if (number[r] < 0) {
      number[r] = static_cast<int>(out.points.size());
      out.points.push_back(0);
    }
    out.label[finite[k]] = number[r];
    ++out.points[number[r]];
  }
  return out;
}

std::vector<int> WithoutBackground(const Cloud& cluster, float tolerance_m) {
  const ComponentLabels c = LabelComponents(cluster, tolerance_m);
  std::vector<int> out;
  if (c.points.empty()) return out;
  // The largest component (the first on ties) is the object's surface.
  const int main = static_cast<int>(
      std::max_element(c.points.begin(), c.points.end()) - c.points.begin());
  // Depth along the line of sight to the surface's centroid.
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < cluster.size(); ++i) {
    if (c.label[i] == main) centroid += cluster[i].getVector3fMap().cast<double>();
  }
  const Eigen::Vector3d ray = centroid.norm() > 0.0
                                  ? Eigen::Vector3d(centroid.normalized())
                                  : Eigen::Vector3d::UnitZ();
  const std::size_t n = c.points.size();
  std::vector<double> nearest(n, std::numeric_limits<double>::infinity());
  double main_farthest = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < cluster.size(); ++i) {
    const int l = c.label[i];
    if (l < 0) continue;
    const double depth = ray.dot(cluster[i].getVector3fMap().cast<double>());
    nearest[l] = std::min(nearest[l], depth);
    if (l == main) main_farthest = std::max(main_farthest, depth);
  }
  out.reserve(cluster.size());
  for (std::size_t i = 0; i < cluster.size(); ++i) {
    const int l = c.label[i];
    if (l < 0) continue;
    if (l != main && nearest[l] > main_farthest + tolerance_m) continue;
    out.push_back(static_cast<int>(i));
  }
  return out;
}

}  // namespace mugshot::internal

namespace mugshot {

Cloud::Ptr DropBackground(const Cloud& cluster,
                         const SegmentationOptions& options,
                         std::vector<int>* indices) {
  // Flying pixels go first: their trail is what joins the object to the
  // background behind it.
  const std::vector<int> surface = internal::WithoutFlyingPixels(
      cluster, 0.5f * options.cluster_tolerance_m);
  Cloud on_surface;
  on_surface.reserve(surface.size());
  for (int i : surface) on_surface.push_back(cluster[i]);
  std::vector<int> keep =
      internal::WithoutBackground(on_surface, options.cluster_tolerance_m);
  for (int& i : keep) i = surface[i];
  auto out = std::make_shared<Cloud>();
  out->reserve(keep.size());
  for (int i : keep) out->push_back(cluster[i]);
  out->width = static_cast<std::uint32_t>(out->size());
  out->height = 1;
  out->is_dense = true;
  if (indices) *indices = std::move(keep);
  return out;
}

}  // namespace mugshot
