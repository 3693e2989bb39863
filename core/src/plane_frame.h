// PlaneFrame: a plane's 2-D coordinates and its extent, the convex hull of
// (some of) its inliers, with the inside tests both segmentation paths run
// per voxel or per pixel. Private to mugshot_core.
//
// Contract: a value type owned by its caller; const member functions may run
// concurrently, BuildHull and BuildRaster may not. Lengths in metres; the
// plane is n.x + d = 0 with |n| = 1. A NaN point is inside nothing.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <vector>

namespace mugshot {
namespace internal {

// The plane's inliers projected into 2-D plane coordinates and their convex
// hull; "inside the extent" is the same test as PCL's
// ExtractPolygonalPrismData over a ConvexHull, without qhull's global state.
class PlaneFrame {
 public:
  explicit PlaneFrame(const Eigen::Vector4f& plane) : plane_(plane) {
    const Eigen::Vector3f n = plane.head<3>();
    Eigen::Vector3f axis = Eigen::Vector3f::UnitX();
    if (std::abs(n.x()) > 0.9f) axis = Eigen::Vector3f::UnitY();
    u_ = n.cross(axis).normalized();
    v_ = n.cross(u_);
  }

  // Signed distance of p from the plane, positive towards the sensor.
  float Height(const Eigen::Vector3f& p) const {
    return plane_.head<3>().dot(p) + plane_[3];
  }
  // p's coordinates along the plane's two in-plane axes.
  Eigen::Vector2f Project(const Eigen::Vector3f& p) const {
    return {u_.dot(p), v_.dot(p)};
  }

  // Sets the extent to the convex hull of pts (plane coordinates); fewer
  // than three distinct points leave it empty, and nothing is inside.
  void BuildHull(const std::vector<Eigen::Vector2f>& pts);

  // Marks the cells of a `cell`-sized grid over the hull's box that lie
  // wholly inside the hull (all four corners inside: it is convex), so that
  // InsideRaster answers most queries with one look-up. At most max_cells.
  void BuildRaster(float cell, int max_cells);
  // InsideFast, answered by one look-up where the raster (BuildRaster)
  // covers q.
  bool InsideRaster(const Eigen::Vector2f& q) const {
    if (!raster_.empty()) {
      const Eigen::Vector2f r = (q - lo_) * inv_cell_;
      if (r.x() >= 0 && r.y() >= 0 && r.x() < rw_ && r.y() < rh_ &&
          raster_[static_cast<size_t>(r.y()) * rw_ + static_cast<int>(r.x())]) {
        return true;
      }
    }
    return InsideFast(q);
  }

  // Same answer as Inside (up to float rounding on the boundary) in
  // O(log hull size): a box test, then a binary search for the fan triangle
  // from vertex 0 that holds q. For per-pixel tests on organized frames.
  bool InsideFast(const Eigen::Vector2f& q) const {
    const int n = static_cast<int>(hull_.size());
    if (n < 3) return false;
    if (q.x() < lo_.x() || q.y() < lo_.y() || q.x() > hi_.x() ||
        q.y() > hi_.y()) {
      return false;
    }
    if (Cross(hull_[0], hull_[1], q) < 0 ||
        Cross(hull_[0], hull_[n - 1], q) > 0) {
      return false;
    }
    int lo = 1, hi = n - 1;
    while (hi - lo > 1) {
      const int mid = (lo + hi) / 2;
      if (Cross(hull_[0], hull_[mid], q) >= 0) {
        lo = mid;
      } else {
        hi = mid;
      }
    }
    return Cross(hull_[lo], hull_[lo + 1], q) >= 0;
  }

  // Whether q (plane coordinates) lies in the extent, boundary included.
  bool Inside(const Eigen::Vector2f& q) const {
    if (hull_.size() < 3) return false;
    for (size_t i = 0, j = hull_.size() - 1; i < hull_.size(); j = i++) {
      if (Cross(hull_[j], hull_[i], q) < 0) return false;
    }
    return true;
  }

 private:
  static float Cross(const Eigen::Vector2f& o, const Eigen::Vector2f& a,
                     const Eigen::Vector2f& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) -
           (a.y() - o.y()) * (b.x() - o.x());
  }
  Eigen::Vector4f plane_;
  Eigen::Vector3f u_, v_;
  std::vector<Eigen::Vector2f> hull_;
  Eigen::Vector2f lo_ = Eigen::Vector2f::Zero(), hi_ = Eigen::Vector2f::Zero();
  std::vector<char> raster_;  // BuildRaster: cell wholly inside the hull
  float inv_cell_ = 0.0f;
  int rw_ = 0, rh_ = 0;
};

}  // namespace internal
}  // namespace mugshot
