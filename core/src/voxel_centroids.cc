// pcl::VoxelGrid's centroids without its sort (voxel_centroids.h): a
// stable radix sort of the points by voxel index, then one mean per voxel.
#include "voxel_centroids.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "cancel.h"

namespace mugshot {
namespace internal {

bool VoxelIndicesFit(const Eigen::Vector3f& min_p,
                     const Eigen::Vector3f& max_p, float leaf) {
  // The float expressions VoxelCentroids and PCL convert to int; a float
  // converts to int only inside [-2^31, 2^31).
  const float inv_leaf = 1.0f / leaf;
  constexpr float kLimit = 2147483648.0f;  // 2^31, exact in float
  for (int a = 0; a < 3; ++a) {
    const float lo = std::floor(min_p[a] * inv_leaf);
    const float hi = std::floor(max_p[a] * inv_leaf);
    if (!(lo >= -kLimit && hi < kLimit)) return false;
  }
  return true;
}

bool VoxelCentroids(const Cloud& in, float leaf, Cloud* out) {
  if (in.empty()) return false;
  const float inv_leaf = 1.0f / leaf;  // PCL: Array4f::Ones() / leaf_size_
  Eigen::Vector3f min_p = in[0].getVector3fMap(), max_p = min_p;
  for (const auto& p : in) {
    min_p = min_p.cwiseMin(p.getVector3fMap());
    max_p = max_p.cwiseMax(p.getVector3fMap());
  }
  if (!VoxelIndicesFit(min_p, max_p, leaf)) return false;
  const std::int64_t dx =
      static_cast<std::int64_t>((max_p[0] - min_p[0]) * inv_leaf) + 1;
  const std::int64_t dy =
      static_cast<std::int64_t>((max_p[1] - min_p[1]) * inv_leaf) + 1;
  const std::int64_t dz =
      static_cast<std::int64_t>((max_p[2] - min_p[2]) * inv_leaf) + 1;
  // In double: at a 5 mm leaf, a cluster spanning 30 km has dx, dy, dz of
  // ~6e6 each, whose int64 product overflows. Exact below 2^53, so the same
  // decision as PCL's int64 test wherever that one is defined.
  if (static_cast<double>(dx) * static_cast<double>(dy) *
          static_cast<double>(dz) >
      static_cast<double>(std::numeric_limits<std::int32_t>::max())) {
    return false;
  }
  int min_b[3], div_b[3];
  for (int a = 0; a < 3; ++a) {
    min_b[a] = static_cast<int>(std::floor(min_p[a] * inv_leaf));
    div_b[a] = static_cast<int>(std::floor(max_p[a] * inv_leaf)) - min_b[a] + 1;
  }
  const std::uint32_t mul_y = static_cast<std::uint32_t>(div_b[0]);
  const std::uint32_t mul_z = mul_y * static_cast<std::uint32_t>(div_b[1]);
  const std::size_t n = in.size();
  std::vector<std::uint32_t> key(n), order(n), tmp(n);
  std::uint32_t max_key = 0;
  for (std::size_t i = 0; i < n; ++i) {
    PollCancel();
    const Point& p = in[i];
    const int i0 = static_cast<int>(std::floor(p.x * inv_leaf) -
                                    static_cast<float>(min_b[0]));
    const int i1 = static_cast<int>(std::floor(p.y * inv_leaf) -
                                    static_cast<float>(min_b[1]));
    const int i2 = static_cast<int>(std::floor(p.z * inv_leaf) -
                                    static_cast<float>(min_b[2]));
    key[i] = static_cast<std::uint32_t>(i0) +
             static_cast<std::uint32_t>(i1) * mul_y +
             static_cast<std::uint32_t>(i2) * mul_z;
    max_key = std::max(max_key, key[i]);
    order[i] = static_cast<std::uint32_t>(i);
  }
  // LSD radix sort of the indices by key, 8 bits a pass, only as many
  // passes as the largest key needs.
  for (int shift = 0; shift < 32 && (max_key >> shift) != 0; shift += 8) {
    std::uint32_t count[257] = {};
    for (std::size_t i = 0; i < n; ++i)
      ++count[((key[order[i]] >> shift) & 0xFF) + 1];
    for (int b = 1; b < 257; ++b) count[b] += count[b - 1];
    for (std::size_t i = 0; i < n; ++i) {
      tmp[count[(key[order[i]] >> shift) & 0xFF]++] = order[i];
    }
    order.swap(tmp);
  }
  out->clear();
  out->reserve(n);
  for (std::size_t b = 0; b < n;) {
    std::size_t e = b + 1;
    const std::uint32_t k = key[order[b]];
    while (e < n && key[order[e]] == k) ++e;
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    for (std::size_t i = b; i < e; ++i) sum += in[order[i]].getVector3fMap();
    Point c;
    c.getVector3fMap() = sum / static_cast<float>(e - b);
    out->push_back(c);
    b = e;
  }
  out->width = static_cast<std::uint32_t>(out->size());
  out->height = 1;
  out->is_dense = true;
  return true;
}

}  // namespace internal
}  // namespace mugshot
