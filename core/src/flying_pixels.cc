#include "flying_pixels.h"

#include "cell_key.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>

namespace mugshot::internal {

std::vector<int> WithoutFlyingPixels(const Cloud& cluster, float leaf_m) {
  std::vector<int> finite;
  finite.reserve(cluster.size());
  for (std::size_t i = 0; i < cluster.size(); ++i) {
    const Point& p = cluster[i];
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) {
      finite.push_back(static_cast<int>(i));
    }
  }
  if (finite.size() < static_cast<std::size_t>(kFlyingPixelMinPoints) ||
      !std::isfinite(leaf_m) || !(leaf_m > 0.0f)) {
    return finite;
  }
  struct Cell {
    int64_t at[3];
    int count = 0;
    int block = 0;  // points in the 27 cells around it
  };
  std::unordered_map<uint64_t, int> cell_of;
  cell_of.reserve(finite.size() / 4 + 16);
  std::vector<Cell> cells;
  std::vector<int> point_cell(finite.size());
  for (std::size_t k = 0; k < finite.size(); ++k) {
    const Point& p = cluster[finite[k]];
    const int64_t at[3] = {static_cast<int64_t>(std::floor(p.x / leaf_m)),
                           static_cast<int64_t>(std::floor(p.y / leaf_m)),
                           static_cast<int64_t>(std::floor(p.z / leaf_m))};
    auto [it, added] = cell_of.emplace(PackCell(at[0], at[1], at[2]),
                                       static_cast<int>(cells.size()));
    if (added) {
      Cell c;
      std::copy(at, at + 3, c.at);
      cells.push_back(c);
    }
    ++cells[it->second].count;
    point_cell[k] = it->second;
  }
  for (Cell& c : cells) {
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          auto it =
              cell_of.find(PackCell(c.at[0] + dx, c.at[1] + dy, c.at[2] + dz));
          if (it != cell_of.end()) c.block += cells[it->second].count;
        }
      }
    }
  }
  std::vector<double> density(finite.size());
  for (std::size_t k = 0; k < finite.size(); ++k) {
    const Point& p = cluster[finite[k]];
    const double range2 = double(p.x) * p.x + double(p.y) * p.y +
                          double(p.z) * p.z;
    density[k] = cells[point_cell[k]].block * std::max(range2, 1e-6);
  }
  std::vector<double> sorted = density;
  auto mid = sorted.begin() + sorted.size() / 2;
  std::nth_element(sorted.begin(), mid, sorted.end());
  const double floor = kFlyingPixelDensityShare * *mid;
  std::vector<int> out;
  out.reserve(finite.size());
  for (std::size_t k = 0; k < finite.size(); ++k) {
    if (density[k] >= floor) out.push_back(finite[k]);
  }
  return out;
}

}  // namespace mugshot::internal
