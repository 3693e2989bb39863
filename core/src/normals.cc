// Surface normals of the descriptors (normals.h): the radius neighbours of
// each query found on a uniform grid of the surface, eight points per step
// in float lanes, and the plane through them as PCL fits it.
#include "normals.h"

#include <pcl/features/normal_3d.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "cancel.h"
#include "descriptor_common.h"

namespace mugshot {
namespace internal {
namespace {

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
    PollCancel();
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
// It replaces PCL's kd-tree radius search and its covariance over index
// lists, which would otherwise dominate the descriptors' cost.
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

}  // namespace

void RadiusNormals(const Cloud::ConstPtr& queries,
                   const Cloud::ConstPtr& surface, float radius,
                   pcl::PointCloud<pcl::Normal>* normals,
                   float cells_per_radius) {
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

}  // namespace internal
}  // namespace mugshot
