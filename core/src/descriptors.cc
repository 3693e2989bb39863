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
constexpr int kDescriptorVersion = 1;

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
  const int i = static_cast<int>(std::floor(static_cast<float>(bins) * unit_value));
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

// Normals of `queries` from the neighbours within `radius` in `surface`
// (finite, dense), oriented towards the origin: what pcl::NormalEstimation
// with a KdTree radius search computes (same neighbour set: squared distance
// strictly below radius^2, as FLANN's RadiusResultSet tests it; the nearest
// neighbour first, as FLANN's sorted result puts it, because PCL's
// covariance shifts the data by its first point; PCL's covariance and
// eigen-solver), only without the kd-tree: the surface is bucketed into a
// dense grid of cells of half the radius, so a query visits a 5x5x5 block
// ((2.5 r)^3, 58 % of the 3x3x3 block of r-sized cells). Callgrind put
// ~75 % of ComputeDescriptors in the kd-tree searches and their result sets.
// Returns false (and leaves `normals` untouched) when the cluster's bounding
// box would need too many cells, e.g. a huge sparse cluster; the caller then
// uses pcl::NormalEstimation.
bool GridNormals(const Cloud& queries, const Cloud& surface, float radius,
                 pcl::PointCloud<pcl::Normal>* normals) {
  if (surface.empty()) return false;
  Eigen::Vector3f lo = surface[0].getVector3fMap(), hi = lo;
  for (const auto& p : surface) {
    lo = lo.cwiseMin(p.getVector3fMap());
    hi = hi.cwiseMax(p.getVector3fMap());
  }
  // Cells of r/2: a neighbour (distance < r) is at most 2 cells away.
  constexpr int kReach = 2;
  const float inv = 2.0f / radius;
  const Eigen::Vector3f extent = (hi - lo) * inv;
  constexpr float kMaxCellsPerAxis = 4096.0f;
  if (!(extent.maxCoeff() < kMaxCellsPerAxis)) return false;
  const int nx = static_cast<int>(extent.x()) + 1;
  const int ny = static_cast<int>(extent.y()) + 1;
  const int nz = static_cast<int>(extent.z()) + 1;
  constexpr std::int64_t kMaxCells = std::int64_t{1} << 22;  // 16 MB of offsets
  if (static_cast<std::int64_t>(nx) * ny * nz > kMaxCells) return false;
  auto cell_of = [&](const Eigen::Vector3f& p, int* c) {
    const Eigen::Vector3f f = (p - lo) * inv;
    c[0] = static_cast<int>(std::floor(f.x()));
    c[1] = static_cast<int>(std::floor(f.y()));
    c[2] = static_cast<int>(std::floor(f.z()));
  };
  auto linear = [&](int x, int y, int z) { return (x * ny + y) * nz + z; };
  const std::size_t n = surface.size();
  std::vector<int> start(static_cast<std::size_t>(nx) * ny * nz + 1, 0);
  std::vector<int> cell(n);
  for (std::size_t i = 0; i < n; ++i) {
    int c[3];
    cell_of(surface[i].getVector3fMap(), c);
    c[0] = std::clamp(c[0], 0, nx - 1);
    c[1] = std::clamp(c[1], 0, ny - 1);
    c[2] = std::clamp(c[2], 0, nz - 1);
    cell[i] = linear(c[0], c[1], c[2]);
    ++start[cell[i] + 1];
  }
  for (std::size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  // Points sorted by cell, positions copied contiguously for the scan.
  std::vector<int> order(n);
  std::vector<Eigen::Vector3f> pos(n);
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) {
      const int k = fill[cell[i]]++;
      order[k] = static_cast<int>(i);
      pos[k] = surface[i].getVector3fMap();
    }
  }

  const float r_sq = static_cast<float>(static_cast<double>(radius) * radius);
  normals->resize(queries.size());
  normals->width = static_cast<std::uint32_t>(queries.size());
  normals->height = 1;
  normals->is_dense = true;
  pcl::Indices nn;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    const Eigen::Vector3f p = queries[q].getVector3fMap();
    int c[3];
    cell_of(p, c);
    nn.clear();
    int nearest = -1;
    float nearest_d = std::numeric_limits<float>::infinity();
    for (int x = std::max(c[0] - kReach, 0);
         x <= std::min(c[0] + kReach, nx - 1); ++x) {
      for (int y = std::max(c[1] - kReach, 0);
           y <= std::min(c[1] + kReach, ny - 1); ++y) {
        const int z0 = std::max(c[2] - kReach, 0);
        const int z1 = std::min(c[2] + kReach, nz - 1);
        if (z0 > z1) continue;
        // Cells along z are adjacent in memory: one contiguous run.
        const int b = start[linear(x, y, z0)], e = start[linear(x, y, z1) + 1];
        for (int k = b; k < e; ++k) {
          const float dx = p.x() - pos[k].x(), dy = p.y() - pos[k].y(),
                      dz = p.z() - pos[k].z();
          const float d = dx * dx + dy * dy + dz * dz;
          if (d < r_sq) {
            if (d < nearest_d) {
              nearest_d = d;
              nearest = static_cast<int>(nn.size());
            }
            nn.push_back(order[k]);
          }
        }
      }
    }
    pcl::Normal& out = (*normals)[q];
    if (nn.empty()) {
      out.normal_x = out.normal_y = out.normal_z = out.curvature =
          std::numeric_limits<float>::quiet_NaN();
      normals->is_dense = false;
      continue;
    }
    std::swap(nn[0], nn[nearest]);
    Eigen::Vector4f plane;
    float curvature = 0.0f;
    if (!pcl::computePointNormal(surface, nn, plane, curvature)) {
      out.normal_x = out.normal_y = out.normal_z = out.curvature =
          std::numeric_limits<float>::quiet_NaN();
      normals->is_dense = false;
      continue;
    }
    pcl::flipNormalTowardsViewpoint(queries[q], 0.0f, 0.0f, 0.0f, plane[0],
                                    plane[1], plane[2]);
    out.normal_x = plane[0];
    out.normal_y = plane[1];
    out.normal_z = plane[2];
    out.curvature = curvature;
  }
  return true;
}

}  // namespace

std::string DescriptorOptions::Fingerprint() const {
  // nlohmann::json keeps object keys sorted, which makes the dump canonical.
  nlohmann::json j;
  j["descriptor_version"] = kDescriptorVersion;
  j["voxel_leaf_m"] = ShortestDouble(voxel_leaf_m);
  j["normal_radius_m"] = ShortestDouble(normal_radius_m);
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
    if (options.voxel_leaf_m > 0.0f) {
      auto down = std::make_shared<Cloud>();
      pcl::VoxelGrid<Point> grid;
      grid.setInputCloud(finite);
      grid.setLeafSize(options.voxel_leaf_m, options.voxel_leaf_m,
                       options.voxel_leaf_m);
      grid.filter(*down);
      // A small, distant object can collapse to a handful of voxels; its
      // descriptor is then better computed from every point than from
      // almost none.
      if (down->size() >= static_cast<std::size_t>(kMinClusterPoints)) {
        sampled = down;
      }
    }

    // Normals of the sampled points from the full-resolution neighbourhood:
    // down-sampling then only thins the VFH's input, not the normals'
    // support. NormalEstimation flips them towards the viewpoint.
    pcl::PointCloud<pcl::Normal> normals;
    if (!GridNormals(*sampled, *finite, options.normal_radius_m, &normals)) {
      pcl::NormalEstimation<Point, pcl::Normal> ne;
      ne.setInputCloud(sampled);
      ne.setSearchSurface(finite);
      ne.setSearchMethod(std::make_shared<pcl::search::KdTree<Point>>());
      ne.setRadiusSearch(options.normal_radius_m);
      ne.setViewPoint(0.0f, 0.0f, 0.0f);
      ne.compute(normals);
    }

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
