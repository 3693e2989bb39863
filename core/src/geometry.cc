// The plane-frame geometry descriptor (ComputeGeometry in descriptors.h):
// height above the supporting plane and the minimum-area rectangle of the
// points projected onto it.
#include <Eigen/Geometry>
#include <algorithm>
#include <optional>
#include <utility>
#include <vector>

#include "descriptor_common.h"
#include "mugshot/core/descriptors.h"
#include "planar.h"

namespace mugshot {
namespace {

using Vec2 = Eigen::Vector2d;

}  // namespace

Geometry ComputeGeometry(const Cloud& cluster,
                         const std::optional<Eigen::Vector4f>& plane) {
  Geometry g;
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(cluster.size());
  for (const auto& p : cluster) {
    if (internal::IsFinite(p)) pts.emplace_back(p.x, p.y, p.z);
  }
  if (pts.empty()) return g;

  std::optional<Eigen::Vector4d> pl;
  if (plane) pl = internal::NormalisePlane(*plane);
  g.plane_known = pl.has_value();
  // Without a plane the camera's -y axis (image up) is the best guess of
  // "up" for a sensor held level, and the lowest point stands in for the
  // base.
  const Eigen::Vector3d up =
      pl ? Eigen::Vector3d(pl->head<3>()) : Eigen::Vector3d(0.0, -1.0, 0.0);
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

}  // namespace mugshot
