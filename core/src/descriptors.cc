#include "mugshot/core/descriptors.h"

#include <pcl/features/normal_3d.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "planar.h"

namespace mugshot {
namespace {

// Bumped whenever the descriptor computation changes in a way that makes
// stored views incomparable with new ones although the options are equal.
// FingerprintTest.DescriptorsOfASeededClusterMatchTheirVersionsGolden holds
// the output of each version (tests/core/golden) and fails when the output
// changes while the version does not.
constexpr int kDescriptorVersion = 2;

bool IsFinite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

bool IsFinite(const pcl::Normal& n) {
  return std::isfinite(n.normal_x) && std::isfinite(n.normal_y) &&
         std::isfinite(n.normal_z);
}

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

// A float as the shortest decimal that reads back to it, so that 0.005f is
// written "0.005" rather than 0.004999999888241291 in the fingerprint.
double ShortestDouble(float v) {
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof(buf), v);
  *res.ptr = '\0';
  return std::strtod(buf, nullptr);
}

// Normalised plane with the sensor on its positive side, or nullopt when the
// coefficients cannot describe a plane.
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

using Vec2 = Eigen::Vector2d;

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
  const Eigen::Vector3f centroid = (c_sum / static_cast<double>(n)).cast<float>();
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
    if (!CentroidPairFeatures(centroid, centroid_normal,
                              points[i].getVector3fMap(),
                              normals[i].getNormalVector3fMap(), f1, f2, f3,
                              f4)) {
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

// pcl::VoxelGrid's output for a finite, dense cloud, computed without its
// sort: the same voxel of each point (PCL's float expressions, copied from
// pcl/filters/impl/voxel_grid.hpp 1.13), the same output order (ascending
// voxel index), each voxel's x, y, z the float mean of its points. PCL sums
// a voxel's points in the order its unstable sort leaves them, this sums
// them in input order (a stable radix sort): the centroids agree up to
// rounding. Colour is not averaged (the sampled cloud only feeds normals
// and VFH). Returns false where PCL would not voxelise (integer index
// overflow: PCL then returns the input); the caller then uses PCL.
bool VoxelCentroids(const Cloud& in, float leaf, Cloud* out) {
  if (in.empty()) return false;
  const float inv_leaf = 1.0f / leaf;  // PCL: Array4f::Ones() / leaf_size_
  Eigen::Vector3f min_p = in[0].getVector3fMap(), max_p = min_p;
  for (const auto& p : in) {
    min_p = min_p.cwiseMin(p.getVector3fMap());
    max_p = max_p.cwiseMax(p.getVector3fMap());
  }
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

// Neighbour sums in eight float lanes, point k of a run in lane k % 8,
// with GCC/Clang vector extensions: one 8-wide vector per sum with AVX2,
// two 4-wide ones (lanes 0-3, 4-7) on baseline x86-64 (SSE2). Both copies do
// the same IEEE operations in each lane (no FMA) and reduce the lanes in the
// same order, so their results are bit-identical. Nothing takes or returns
// a vector by value (that would differ in ABI between the copies); the
// helpers are forced inline into the per-ISA entry points.
using V8f = float __attribute__((vector_size(32)));
using V8i = std::int32_t __attribute__((vector_size(32)));
using V4f = float __attribute__((vector_size(16)));
using V4i = std::int32_t __attribute__((vector_size(16)));
#define MUGSHOT_INLINE inline __attribute__((always_inline))

// Sorted-by-cell surface of GridNormals, cells of r / cells_per_radius.
struct NormalGrid {
  float cells_per_radius = 2.0f;
  Eigen::Vector3f lo;
  float inv = 0.0f;  // cells per metre
  int nx = 0, ny = 0, nz = 0;
  std::vector<int> start;  // first point of each cell (x-major, z fastest)
  // Positions sorted by cell, one array per axis, padded so that the last
  // step of a run may read 8 floats past its end (those lanes are masked).
  std::vector<float> xs, ys, zs;
  float r_sq = 0.0f;
};

// Neighbour moments of one query relative to the query point.
struct QueryMoments {
  int count = 0;
  double s[9] = {};  // x, y, z, xx, xy, xz, yy, yz, zz
};

template <typename VF, typename VI>
struct LaneMoments {
  VF s[9];
  VI count;
};

// The W points from index k of the grid arrays that lie strictly closer
// than r (d < r_sq in float, the test FLANN's RadiusResultSet applies) and
// whose lane is set in `valid`.
template <typename VF, typename VI>
MUGSHOT_INLINE void Accumulate(const NormalGrid& g, int k, const VF& qx,
                               const VF& qy, const VF& qz, const VF& r_sq,
                               const VI& valid, LaneMoments<VF, VI>* m) {
  VF x, y, z;
  std::memcpy(&x, &g.xs[k], sizeof(x));
  std::memcpy(&y, &g.ys[k], sizeof(y));
  std::memcpy(&z, &g.zs[k], sizeof(z));
  const VF dx = x - qx, dy = y - qy, dz = z - qz;
  const VF d = dx * dx + dy * dy + dz * dz;
  const VI in = (d < r_sq) & valid;
  const VF mx = reinterpret_cast<VF>(reinterpret_cast<VI>(dx) & in);
  const VF my = reinterpret_cast<VF>(reinterpret_cast<VI>(dy) & in);
  const VF mz = reinterpret_cast<VF>(reinterpret_cast<VI>(dz) & in);
  m->count -= in;
  m->s[0] += mx;
  m->s[1] += my;
  m->s[2] += mz;
  m->s[3] += mx * dx;
  m->s[4] += mx * dy;
  m->s[5] += mx * dz;
  m->s[6] += my * dy;
  m->s[7] += my * dz;
  m->s[8] += mz * dz;
}

// Sums over the neighbours of every query: for each (x, y) column of cells
// that can reach the sphere, the z-run of cells the sphere can reach
// (contiguous in memory), eight points per step, no index list. Column and
// run selection only has to be conservative (the point test decides); the
// margins (in cells) cover the rounding of a point's cell coordinate, below
// 1e-3 of a cell for boxes under 4096 cells.
// VF/VI: 4- or 8-lane vectors (W); kParts = 8 / W vectors make one step.
template <typename VF, typename VI>
MUGSHOT_INLINE void ScanQueries(const NormalGrid& g, const Cloud& queries,
                                QueryMoments* out) {
  constexpr int kW = sizeof(VF) / sizeof(float);
  constexpr int kParts = 8 / kW;
  constexpr float kCellMargin = 1e-3f;
  const float reach = g.cells_per_radius * (1.0f + 1e-4f) + kCellMargin;
  const VF r_sq = VF{} + g.r_sq;
  VI lanes[kParts];
  for (int p = 0; p < kParts; ++p) {
    for (int l = 0; l < kW; ++l) lanes[p][l] = p * kW + l;
  }
  const VI all = lanes[0] >= 0;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    const Point& query = queries[q];
    QueryMoments& result = out[q];
    result = QueryMoments();
    if (!IsFinite(query)) continue;
    LaneMoments<VF, VI> m[kParts];
    for (auto& part : m) {
      for (auto& s : part.s) s = VF{};
      part.count = VI{};
    }
    const float fx = (query.x - g.lo.x()) * g.inv;
    const float fy = (query.y - g.lo.y()) * g.inv;
    const float fz = (query.z - g.lo.z()) * g.inv;
    const VF qx = VF{} + query.x, qy = VF{} + query.y, qz = VF{} + query.z;
    // Truncation instead of floor (not an instruction before SSE4.1): they
    // differ only below 0, where the clamp to the grid gives the same lower
    // bound and an upper bound of 0 instead of -1 (a harmless extra run).
    const int x0 = std::max(static_cast<int>(fx - reach), 0);
    const int x1 = std::min(static_cast<int>(fx + reach), g.nx - 1);
    const int y0 = std::max(static_cast<int>(fy - reach), 0);
    const int y1 = std::min(static_cast<int>(fy + reach), g.ny - 1);
    for (int x = x0; x <= x1; ++x) {
      // Distance (in cells) from the query to the column's x slab.
      const float gx = std::max(std::max(0.0f, x - fx), fx - (x + 1));
      for (int y = y0; y <= y1; ++y) {
        const float gy = std::max(std::max(0.0f, y - fy), fy - (y + 1));
        const float left = reach * reach - (gx * gx + gy * gy);
        if (left < 0.0f) continue;
        const float t = std::sqrt(left) + kCellMargin;
        const int z0 = std::max(static_cast<int>(fz - t), 0);
        const int z1 = std::min(static_cast<int>(fz + t), g.nz - 1);
        if (z0 > z1) continue;
        const int column = (x * g.ny + y) * g.nz;
        const int b = g.start[column + z0], e = g.start[column + z1 + 1];
        int k = b;
        for (; k + 8 <= e; k += 8) {
          for (int p = 0; p < kParts; ++p) {
            Accumulate(g, k + p * kW, qx, qy, qz, r_sq, all, &m[p]);
          }
        }
        if (k < e) {
          for (int p = 0; p < kParts; ++p) {
            const VI tail = lanes[p] < (e - k);
            Accumulate(g, k + p * kW, qx, qy, qz, r_sq, tail, &m[p]);
          }
        }
      }
    }
    // Lanes 0..7 in order, in double: the same sum for both copies.
    for (int j = 0; j < 9; ++j) {
      double sum = 0.0;
      for (int p = 0; p < kParts; ++p) {
        for (int l = 0; l < kW; ++l) sum += m[p].s[j][l];
      }
      result.s[j] = sum;
    }
    for (int p = 0; p < kParts; ++p) {
      for (int l = 0; l < kW; ++l) result.count += m[p].count[l];
    }
  }
}

void ScanQueriesBaseline(const NormalGrid& g, const Cloud& queries,
                         QueryMoments* out) {
  ScanQueries<V4f, V4i>(g, queries, out);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("avx2"))) void ScanQueriesAvx2(const NormalGrid& g,
                                                     const Cloud& queries,
                                                     QueryMoments* out) {
  ScanQueries<V8f, V8i>(g, queries, out);
}
bool HasAvx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}
#endif

// Normals of `queries` from the neighbours closer than `radius` in `surface`
// (finite), oriented towards the origin: what pcl::NormalEstimation with a
// KdTree radius search computes, up to float rounding. The neighbour set is
// the same (squared float distance strictly below r^2, as FLANN's
// RadiusResultSet tests it); so is the normal's computation from the
// neighbours' mean and covariance (PCL's solvePlaneParameters, i.e. its
// eigen33 and curvature, then flipNormalTowardsViewpoint). Only the sums
// differ: taken relative to the query point in eight float lanes and
// combined in double, where PCL sums in one float accumulator relative to
// its first neighbour (the difference is rounding). Fewer than 3 neighbours
// give a NaN normal, as in PCL; so does a non-finite query.
// Callgrind put ~75 % of the descriptor cost in PCL's kd-tree search (before
// the 04:15 pass), then ~70 % in the point-by-point scan and PCL's
// covariance over index lists (before the descriptors pass).
// cells_per_radius (> 0): the grid's cells are radius / cells_per_radius.
// The neighbours found do not depend on it, the cost does: each query visits
// ~(2 cells_per_radius + 1)^2 columns of cells, and every point in them. Two
// per radius suit a full-resolution surface (~150 points within 1.5 cm); on
// voxel centroids (~30) the visits dominate and one per radius is faster
// (docs/PERFORMANCE.md, "Normals from the voxel centroids").
// Returns false (and leaves `normals` untouched) when the cluster's bounding
// box would need too many cells, e.g. a huge sparse cluster; the caller then
// uses pcl::NormalEstimation.
bool GridNormals(const Cloud& queries, const Cloud& surface, float radius,
                 float cells_per_radius,
                 pcl::PointCloud<pcl::Normal>* normals) {
  if (surface.empty()) return false;
  NormalGrid g;
  g.lo = surface[0].getVector3fMap();
  Eigen::Vector3f hi = g.lo;
  for (const auto& p : surface) {
    g.lo = g.lo.cwiseMin(p.getVector3fMap());
    hi = hi.cwiseMax(p.getVector3fMap());
  }
  g.cells_per_radius = cells_per_radius;
  g.inv = cells_per_radius / radius;
  const Eigen::Vector3f extent = (hi - g.lo) * g.inv;
  constexpr float kMaxCellsPerAxis = 4096.0f;
  if (!(extent.maxCoeff() < kMaxCellsPerAxis)) return false;
  g.nx = static_cast<int>(extent.x()) + 1;
  g.ny = static_cast<int>(extent.y()) + 1;
  g.nz = static_cast<int>(extent.z()) + 1;
  constexpr std::int64_t kMaxCells = std::int64_t{1} << 22;  // 16 MB of offsets
  if (static_cast<std::int64_t>(g.nx) * g.ny * g.nz > kMaxCells) return false;
  const std::size_t n = surface.size();
  g.start.assign(static_cast<std::size_t>(g.nx) * g.ny * g.nz + 1, 0);
  std::vector<int> cell(n);
  for (std::size_t i = 0; i < n; ++i) {
    // p - lo >= 0, so truncation is floor.
    const Eigen::Vector3f f = (surface[i].getVector3fMap() - g.lo) * g.inv;
    const int cx = std::min(static_cast<int>(f.x()), g.nx - 1);
    const int cy = std::min(static_cast<int>(f.y()), g.ny - 1);
    const int cz = std::min(static_cast<int>(f.z()), g.nz - 1);
    cell[i] = (cx * g.ny + cy) * g.nz + cz;
    ++g.start[cell[i] + 1];
  }
  for (std::size_t c = 1; c < g.start.size(); ++c) g.start[c] += g.start[c - 1];
  g.xs.assign(n + 8, 0.0f);
  g.ys.assign(n + 8, 0.0f);
  g.zs.assign(n + 8, 0.0f);
  {
    std::vector<int> fill(g.start.begin(), g.start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) {
      const int k = fill[cell[i]]++;
      g.xs[k] = surface[i].x;
      g.ys[k] = surface[i].y;
      g.zs[k] = surface[i].z;
    }
  }
  g.r_sq = static_cast<float>(static_cast<double>(radius) * radius);

  std::vector<QueryMoments> moments(queries.size());
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (HasAvx2()) {
    ScanQueriesAvx2(g, queries, moments.data());
  } else {
    ScanQueriesBaseline(g, queries, moments.data());
  }
#else
  ScanQueriesBaseline(g, queries, moments.data());
#endif

  normals->resize(queries.size());
  normals->width = static_cast<std::uint32_t>(queries.size());
  normals->height = 1;
  normals->is_dense = true;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    const QueryMoments& m = moments[q];
    pcl::Normal& out = (*normals)[q];
    if (m.count < 3) {
      // No neighbour (PCL: the search returns 0) or too few for a plane
      // (computePointNormal): both NaN.
      out.normal_x = out.normal_y = out.normal_z = out.curvature =
          std::numeric_limits<float>::quiet_NaN();
      normals->is_dense = false;
      continue;
    }
    const double inv_n = 1.0 / m.count;
    const double mx = m.s[0] * inv_n, my = m.s[1] * inv_n, mz = m.s[2] * inv_n;
    Eigen::Matrix3f cov;
    cov(0, 0) = static_cast<float>(m.s[3] * inv_n - mx * mx);
    cov(0, 1) = cov(1, 0) = static_cast<float>(m.s[4] * inv_n - mx * my);
    cov(0, 2) = cov(2, 0) = static_cast<float>(m.s[5] * inv_n - mx * mz);
    cov(1, 1) = static_cast<float>(m.s[6] * inv_n - my * my);
    cov(1, 2) = cov(2, 1) = static_cast<float>(m.s[7] * inv_n - my * mz);
    cov(2, 2) = static_cast<float>(m.s[8] * inv_n - mz * mz);
    float nx_out, ny_out, nz_out, curvature;
    pcl::solvePlaneParameters(cov, nx_out, ny_out, nz_out, curvature);
    pcl::flipNormalTowardsViewpoint(queries[q], 0.0f, 0.0f, 0.0f, nx_out,
                                    ny_out, nz_out);
    out.normal_x = nx_out;
    out.normal_y = ny_out;
    out.normal_z = nz_out;
    out.curvature = curvature;
  }
  return true;
}
#undef MUGSHOT_INLINE

// GridNormals, or pcl::NormalEstimation where the grid would be too large.
// surface: finite. May throw (PCL).
void RadiusNormals(const Cloud::ConstPtr& queries,
                   const Cloud::ConstPtr& surface, float radius,
                   pcl::PointCloud<pcl::Normal>* normals,
                   float cells_per_radius = 2.0f) {
  if (GridNormals(*queries, *surface, radius, cells_per_radius, normals)) {
    return;
  }
  pcl::NormalEstimation<Point, pcl::Normal> ne;
  ne.setInputCloud(queries);
  ne.setSearchSurface(surface);
  ne.setSearchMethod(std::make_shared<pcl::search::KdTree<Point>>());
  ne.setRadiusSearch(radius);
  ne.setViewPoint(0.0f, 0.0f, 0.0f);
  ne.compute(*normals);
}

}  // namespace

StatusOr<pcl::PointCloud<pcl::Normal>> ComputeNormals(const Cloud& queries,
                                                      const Cloud& surface,
                                                      float radius_m) {
  if (!std::isfinite(radius_m) || radius_m <= 0.0f) {
    return InvalidArgumentError("normals: radius must be finite and > 0");
  }
  pcl::PointCloud<pcl::Normal> normals;
  try {
    Cloud::Ptr finite = FiniteCopy(surface);
    if (finite->empty()) {
      // No neighbours anywhere: every normal is NaN, as PCL reports it.
      pcl::Normal nan;
      nan.normal_x = nan.normal_y = nan.normal_z = nan.curvature =
          std::numeric_limits<float>::quiet_NaN();
      normals.assign(queries.size(), nan);
      normals.is_dense = queries.empty();
      return normals;
    }
    RadiusNormals(std::make_shared<Cloud>(queries), finite, radius_m, &normals);
  } catch (const std::exception& e) {
    return InternalError(std::string("normals: PCL threw: ") + e.what());
  }
  return normals;
}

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

Geometry ComputeGeometry(const Cloud& cluster,
                         const std::optional<Eigen::Vector4f>& plane) {
  Geometry g;
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(cluster.size());
  for (const auto& p : cluster) {
    if (IsFinite(p)) pts.emplace_back(p.x, p.y, p.z);
  }
  if (pts.empty()) return g;

  std::optional<Eigen::Vector4d> pl;
  if (plane) pl = NormalisePlane(*plane);
  g.plane_known = pl.has_value();
  // Without a plane the camera's -y axis (image up) is the best guess of
  // "up" for a sensor held level, and the lowest point stands in for the
  // base.
  const Eigen::Vector3d up = pl ? Eigen::Vector3d(pl->head<3>())
                                : Eigen::Vector3d(0.0, -1.0, 0.0);
  const Eigen::Vector3d e1 = up.unitOrthogonal();
  const Eigen::Vector3d e2 = up.cross(e1);

  std::vector<double> heights(pts.size());
  std::vector<Vec2> flat(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    heights[i] = up.dot(pts[i]) + (pl ? (*pl)[3] : 0.0);
    flat[i] = Vec2(e1.dot(pts[i]), e2.dot(pts[i]));
  }
  // Extremes, not percentiles: trimming a fraction of the points cuts
  // round objects (a disc's 1% quantile lies 2.6 mm inside a 40 mm radius)
  // and thin tops while still not removing the noise bias on boxes, so the
  // geometry is the plain envelope and overestimates by roughly 3 sigma of
  // the sensor noise per side (see descriptors.h).
  const auto [lowest, highest] =
      std::minmax_element(heights.begin(), heights.end());
  const double base = pl ? 0.0 : *lowest;
  g.height_m = static_cast<float>(std::max(0.0, *highest - base));

  const internal::Rect2D rect =
      internal::MinAreaRect(internal::ConvexHull(std::move(flat)));
  g.major_m = static_cast<float>(rect.major);
  g.minor_m = static_cast<float>(rect.minor);
  return g;
}

std::vector<float> ComputeColorHistogram(const Cloud& cluster, int bins,
                                         ColorSpace space) {
  if (bins <= 0) return {};
  std::vector<double> counts(3 * static_cast<std::size_t>(bins), 0.0);
  double n = 0.0;
  for (const auto& p : cluster) {
    if (!IsFinite(p)) continue;
    const int r = p.r, g = p.g, b = p.b;
    int c[3];
    if (space == ColorSpace::kRgb) {
      // [0, 256) split into equal bins; integer maths keeps 255 in the top
      // bin and 0 in the bottom one exactly.
      c[0] = r * bins / 256;
      c[1] = g * bins / 256;
      c[2] = b * bins / 256;
    } else {
      // Integer ratios make the chromaticity bins exactly invariant to a
      // brightness scale. Black has no chromaticity: count it as neutral.
      const int sum = r + g + b;
      const int s = sum > 0 ? sum : 3;
      const int rr = sum > 0 ? r : 1, gg = sum > 0 ? g : 1;
      c[0] = std::min(rr * bins / s, bins - 1);
      c[1] = std::min(gg * bins / s, bins - 1);
      c[2] = sum * bins / (3 * 256);
    }
    for (int k = 0; k < 3; ++k) counts[k * bins + c[k]] += 1.0;
    n += 1.0;
  }
  std::vector<float> out(counts.size(), 0.0f);
  if (n == 0.0) return out;
  for (std::size_t i = 0; i < counts.size(); ++i) {
    out[i] = static_cast<float>(counts[i] / n);
  }
  return out;
}

StatusOr<ViewDescriptor> ComputeDescriptors(
    const Cloud& cluster, const std::optional<Eigen::Vector4f>& plane,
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
  if (plane && !NormalisePlane(*plane)) {
    return InvalidArgumentError("degenerate plane coefficients");
  }
  Cloud::Ptr finite = FiniteCopy(cluster);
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
    Cloud::Ptr sampled = finite;
    // Every point, or the stride of a degenerate cloud (below).
    Cloud::Ptr surface = finite;
    if (options.voxel_leaf_m > 0.0f) {
      auto down = std::make_shared<Cloud>();
      if (!VoxelCentroids(*finite, options.voxel_leaf_m, down.get())) {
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
          strided->push_back(
              (*finite)[static_cast<std::size_t>(static_cast<double>(i) * step)]);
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
        if (VoxelCentroids(*surface, options.normal_support_leaf_m,
                           thin.get()) &&
            thin->size() >= static_cast<std::size_t>(kMinClusterPoints)) {
          support = thin;
        }
      }
    }
    // About three leaves per cell on a thinned surface, within r/2..2r
    // (see GridNormals).
    const float cells_per_radius =
        support == surface
            ? 2.0f
            : std::clamp(options.normal_radius_m /
                             (3.0f * options.normal_support_leaf_m),
                         0.5f, 2.0f);
    pcl::PointCloud<pcl::Normal> normals;
    RadiusNormals(sampled, support, options.normal_radius_m, &normals,
                  cells_per_radius);

    auto vfh = ComputeVfh(*sampled, normals, options, /*renormalize=*/true);
    if (!vfh.ok()) {
      if (vfh.status().code() == StatusCode::kInvalidArgument) {
        return InvalidArgumentError(
            "cluster too sparse for normal_radius_m: " +
            vfh.status().message());
      }
      return vfh.status();
    }
    d.vfh = std::move(vfh).value();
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
    d.color = ComputeColorHistogram(*finite, options.color_bins,
                                    options.color_space);
  }
  return d;
}

}  // namespace mugshot
