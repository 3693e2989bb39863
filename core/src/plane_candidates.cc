// The table choice both segmentation paths share (plane_candidates.h):
// which candidate plane objects stand on, which candidates are walls next
// to it, and which patches of a plane make up its extent.

#include "plane_candidates.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <vector>

#include "planar.h"

namespace mugshot {
namespace internal {
namespace {

// IsWall: a candidate at most this |cos| to the chosen plane whose inliers
// span kWallMinSpanM in height, or reach kWallBelowTopM below the chosen
// plane, is a wall, not an object face.
constexpr float kWallMaxCos = 0.5f;
constexpr float kWallMinSpanM = 0.40f;
constexpr float kWallBelowTopM = 0.03f;
// Top-surface rule (ChooseCandidate): planes this parallel, this far apart.
constexpr float kParallelCos = 0.95f;
constexpr float kTopSurfaceMarginM = 0.05f;
// |cos| between plane normal and viewing ray below which a plane is seen
// nearly edge-on; its weight ramps down linearly to 0 at cos = 0, because
// edge-on fits are unreliable and are rarely what objects stand on.
constexpr float kFullFacingCos = 0.3f;

// The plane's extent is the hull of its connected patches near its largest
// one, not of all its inliers: the infinite table plane also grazes far
// things at table height (a strip of the back wall, the tops of boxes across
// the room), and a hull reaching them would let a whole distant wall count
// as "on the table". Nor the largest patch alone: a row of objects from the
// image's bottom edge to the back (each hiding the table behind it) cuts the
// visible table in two, and the objects beyond the cut would fall outside.
// Patches of at least kTablePatchMinShare of the largest join when their
// hulls come within kTablePatchMaxGapM (internal::SelectTablePatches): an
// object's own footprint and shadow are narrower across than that. The
// joined extent is only the chosen plane's: which plane is the table is
// decided on the largest patches, else a floor that the table cuts into
// pieces would span the table and win as "supporting" everything on it.
// Connectivity is 8-neighbourhood on a kPatchCellM grid in plane coordinates.
constexpr double kTablePatchMinShare = 0.05;
constexpr double kTablePatchMaxGapM = 0.25;

}  // namespace

bool IsWall(const std::vector<Candidate>& cands, size_t best, size_t j,
            const std::function<Eigen::Vector3f(int)>& point_of) {
  if (j == best) return false;
  const Candidate& table = cands[best];
  const float cos_normals =
      std::abs(cands[j].plane.head<3>().dot(table.plane.head<3>()));
  if (cos_normals > kWallMaxCos) return false;
  float lo = std::numeric_limits<float>::max();
  float hi = std::numeric_limits<float>::lowest();
  for (int c : cands[j].inliers) {
    const float h = table.frame->Height(point_of(c));
    lo = std::min(lo, h);
    hi = std::max(hi, h);
  }
  return !(hi - lo < kWallMinSpanM && lo > -kWallBelowTopM);
}

Eigen::Vector4f Orient(const Eigen::VectorXf& c) {
  Eigen::Vector4f plane(c[0], c[1], c[2], c[3]);
  const float norm = plane.head<3>().norm();
  if (norm > 0) plane /= norm;
  if (plane[3] < 0) plane = -plane;
  return plane;
}

// keep[i] for each patch (its points in plane coordinates, and the points
// it stands for; null weights = one per point).
std::vector<char> ChooseTablePatches(
    const std::vector<std::vector<Eigen::Vector2d>>& points,
    const std::vector<long>* weights) {
  std::vector<long> w;
  if (weights) {
    w = *weights;
  } else {
    for (const auto& p : points) w.push_back(static_cast<long>(p.size()));
  }
  const long heaviest = w.empty() ? 0 : *std::max_element(w.begin(), w.end());
  std::vector<char> keep(points.size(), 0);
  // Hulls only of patches that can join: the rest are most of the patches
  // (noise specks) and none of the time. The usual single candidate needs
  // no hull at all.
  std::vector<size_t> candidates;
  for (size_t i = 0; i < points.size(); ++i) {
    if (static_cast<double>(w[i]) >= kTablePatchMinShare * heaviest) {
      candidates.push_back(i);
    }
  }
  if (candidates.size() == 1) {
    keep[candidates[0]] = 1;
    return keep;
  }
  std::vector<std::vector<Eigen::Vector2d>> hulls(points.size());
  for (size_t i : candidates) hulls[i] = internal::ConvexHull(points[i]);
  for (size_t i : internal::SelectTablePatches(hulls, w, kTablePatchMinShare,
                                               kTablePatchMaxGapM)) {
    keep[i] = 1;
  }
  return keep;
}

// Picks the plane that objects stand on: a plane that supports clusters beats
// one that does not (a wall behind a table supports nothing once the table's
// own points are excluded); among equals, more points (full resolution, so
// nearer planes weigh more) and a plane facing the sensor win.
// supported_weight(i): the Support of candidate i, full-res points of the
// clusters above it (SupportedWeight, or its organized-frame estimate).
size_t ChooseCandidate(std::vector<Candidate>* cands,
                       const SegmentationOptions& options,
                       const std::function<Support(size_t)>& supported_weight) {
  if (cands->size() == 1) return 0;
  size_t best = 0;
  bool best_supports = false;
  double best_score = -1;
  for (size_t i = 0; i < cands->size(); ++i) {
    Candidate& c = (*cands)[i];
    const Support support = supported_weight(i);
    c.supported = support.supported;
    c.hosted = support.hosted;
    const bool supports = c.supported >= options.min_cluster_points;
    const double facing = std::min(1.0f, c.facing / kFullFacingCos);
    const double score = facing * static_cast<double>(c.weight + c.supported);
    if ((supports && !best_supports) ||
        (supports == best_supports && score > best_score)) {
      best = i;
      best_supports = supports;
      best_score = score;
    }
  }
  // The candidate parallel to `from` that lies nearest the sensor, by more
  // than the margin each time it replaces the one before, among those
  // `qualifies` accepts; `from` itself when there is none.
  auto topmost_parallel = [&](size_t from, auto&& qualifies) {
    const Eigen::Vector3f n = (*cands)[from].plane.head<3>();
    size_t top = from;
    for (size_t i = 0; i < cands->size(); ++i) {
      const Candidate& c = (*cands)[i];
      if (!qualifies(c)) continue;
      if (std::abs(c.plane.head<3>().dot(n)) < kParallelCos) continue;
      if (c.plane[3] < (*cands)[top].plane[3] - kTopSurfaceMarginM) top = i;
    }
    return top;
  };
  // Objects stand on the top surface: when a parallel plane nearer the
  // sensor (a table top above the floor) also supports objects, it wins even
  // though the floor has more points. Without this, a far view picks the
  // floor and the objects on the table are "too high" to be objects.
  if (best_supports) {
    best = topmost_parallel(best, [&](const Candidate& c) {
      return c.supported >= options.min_cluster_points;
    });
  }
  // The same for a top surface whose objects do not visibly reach it (seen
  // steeply from above, a sitting teddy's lowest visible point is 6 cm up;
  // noise eats the bottoms): a parallel plane nearer the sensor wins when
  // the object weight above it exceeds what the chosen plane supports.
  const long chosen_supported = (*cands)[best].supported;
  best = topmost_parallel(best, [&](const Candidate& c) {
    return c.hosted >= options.min_cluster_points &&
           c.hosted > chosen_supported;
  });
  return best;
}

}  // namespace internal
}  // namespace mugshot
