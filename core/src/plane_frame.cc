// PlaneFrame's extent (plane_frame.h): the hull of the inliers and its
// raster of wholly-inside cells.

#include "plane_frame.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "planar.h"

namespace mugshot {
namespace internal {

void PlaneFrame::BuildHull(const std::vector<Eigen::Vector2f>& pts) {
  std::vector<Eigen::Vector2d> in;
  in.reserve(pts.size());
  for (const auto& p : pts) in.push_back(p.cast<double>());
  const std::vector<Eigen::Vector2d> h = internal::ConvexHull(std::move(in));
  hull_.clear();
  if (h.size() < 3) return;  // degenerate: nothing is inside
  for (const auto& p : h) hull_.push_back(p.cast<float>());
  lo_ = hi_ = hull_[0];
  for (const auto& p : hull_) {
    lo_ = lo_.cwiseMin(p);
    hi_ = hi_.cwiseMax(p);
  }
}

void PlaneFrame::BuildRaster(float cell, int max_cells) {
  raster_.clear();
  if (hull_.size() < 3) return;
  const Eigen::Vector2f size = hi_ - lo_;
  cell = std::max(
      cell, std::sqrt(size.x() * size.y() / static_cast<float>(max_cells)));
  if (!(cell > 0.0f)) return;
  inv_cell_ = 1.0f / cell;
  rw_ = static_cast<int>(size.x() * inv_cell_) + 1;
  rh_ = static_cast<int>(size.y() * inv_cell_) + 1;
  std::vector<char> corner(static_cast<size_t>(rw_ + 1) * (rh_ + 1));
  for (int y = 0; y <= rh_; ++y) {
    for (int x = 0; x <= rw_; ++x) {
      corner[static_cast<size_t>(y) * (rw_ + 1) + x] =
          InsideFast(lo_ + Eigen::Vector2f(x, y) * cell);
    }
  }
  raster_.assign(static_cast<size_t>(rw_) * rh_, 0);
  for (int y = 0; y < rh_; ++y) {
    for (int x = 0; x < rw_; ++x) {
      const size_t c = static_cast<size_t>(y) * (rw_ + 1) + x;
      raster_[static_cast<size_t>(y) * rw_ + x] = corner[c] && corner[c + 1] &&
                                                  corner[c + rw_ + 1] &&
                                                  corner[c + rw_ + 2];
    }
  }
}

}  // namespace internal
}  // namespace mugshot
