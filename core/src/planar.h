// Internal 2D geometry helpers shared by geometry.cc (ComputeGeometry
// extents) and pipeline.cc (plane box). Private to mugshot_core; not
// installed and not part of the public API.
//
// Contract:
//  - Coordinates are metres in whatever 2D frame the caller projected into;
//    angles are radians.
//  - Pure functions: no state, no allocation beyond the returned value,
//    safe to call concurrently from any number of threads.
//  - ConvexHull ignores points with a non-finite coordinate; MinAreaRect
//    takes its output.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace mugshot {
namespace internal {

// Convex hull by Andrew's monotone chain: vertices counter-clockwise, no
// collinear vertices and no repeated end point. Duplicate points and points
// with a NaN or infinite coordinate are removed first.
// Fewer than 3 distinct points are returned as-is (sorted by x, then y), so
// empty input gives an empty hull and fully collinear input gives its two
// end points.
std::vector<Eigen::Vector2d> ConvexHull(std::vector<Eigen::Vector2d> pts);

struct Rect2D {
  double major = 0.0;    // longer side length, metres
  double minor = 0.0;    // shorter side length, metres (0 for a segment)
  double yaw_rad = 0.0;  // angle of the major side from the x axis towards
                         // y, folded into (-pi/2, pi/2] (a side has no sign)
  Eigen::Vector2d center = Eigen::Vector2d::Zero();  // rectangle centre
};

// Minimum-area enclosing rectangle of a convex hull as returned by
// ConvexHull (one side of the optimum lies on a hull edge, so every edge
// direction is tried; O(h^2)). Exact area ties keep the candidate with the
// longest extent along its edge, so a segment reports its length.
// Degenerate input: an empty hull gives all zeros; a single point gives zero
// sides and yaw with center at that point; two points give major = their
// distance, minor = 0.
Rect2D MinAreaRect(const std::vector<Eigen::Vector2d>& hull);

}  // namespace internal
}  // namespace mugshot
