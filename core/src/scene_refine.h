// Internal robustness steps of SegmentScene that do not depend on how the
// clusters were found (voxel grid or organized image): a depth-noise model
// of the supporting plane measured on the scene itself, and the merging of
// clusters that stand on the same footprint. Private to mugshot_core.
//
// Why: on a noisy sensor (2-3x Kinect v1 axial noise at 1-1.4 m) a fixed
// 8 mm "above the plane" cut lets several percent of the table's own points
// through, and the 1.5 cm clustering joins them into a table-sized blob;
// and a mug seen from above splits into its front wall and its inner far
// wall when noise breaks the thin rim. Both thresholds here come from the
// scene (the plane's inlier residuals) or from geometry that cannot happen
// (two objects on one footprint), never from a test set.
//
// Contract: lengths in metres; pure functions, no state, safe to call
// concurrently; non-finite points are skipped.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/segmentation.h"

namespace mugshot {
namespace internal {

// sigma(r) = base_m + quadratic_per_m * r^2: the standard deviation of a
// point's position along its viewing ray at range r (the axial noise of a
// structured-light or stereo sensor). A surface whose normal makes cosine c
// with the ray sees c * sigma(r) of it across the surface.
struct DepthNoise {
  float base_m = 0.0f;
  float quadratic_per_m = 0.0f;
  int samples = 0;  // points the fit used; 0 = no model (Sigma returns 0)
  float Sigma(float z) const { return base_m + quadratic_per_m * z * z; }
};

// Fits DepthNoise to the signed distances of the scene's points that lie
// within band_m of the plane and within max_range_m, taking every
// stride-th point, each divided by |cos| of its ray with the plane normal
// (points with |cos| < 0.3 are skipped) so that the model is the axial
// noise. The residuals are binned by range (8 bins of equal
// count); each bin's sigma is 1.4826 * MAD (robust to the object bases that
// fall inside the band), then sigma ~ a + b z^2 by least squares with a, b
// >= 0. Fewer than 400 samples: samples = 0 and Sigma() == 0.
DepthNoise FitPlaneNoise(const Cloud& scene, const Eigen::Vector4f& plane,
                         float band_m, float max_range_m, int stride);

// Merges clusters whose footprints on the plane overlap: the convex hulls of
// their points projected onto the plane intersect over at least
// min_overlap of the smaller hull's area (objects cannot interpenetrate, so
// such clusters are parts of one object, or one object standing on
// another). Merged clusters keep their input-cloud indices (sorted) and
// points; the result is sorted by size, largest first. Clusters with fewer
// than 3 distinct footprint points never merge.
//
// HalvesRule also merges two clusters that are the two halves of one
// footprint: a mug seen from above splits into its outer front wall and its
// inner back wall when its inside bottom lies within the "above the table"
// cut and the rim between them drops out. The two footprints are opposite
// arcs that do not overlap. Two tests, each of which merges:
// - adjacent halves: the farther cluster is hollow towards the sensor (the
//   inside of a wall), the nearer convex (an outer wall) and clearly less
//   hollow, their hulls close, their tops alike, their union no longer
//   than either alone by much, and the shorter lying within the longer
//   across the line of sight (a handle may stick out on one side);
// - coincident silhouettes: two halves that pass the concavity and the tops
//   and share the object's silhouette across the front wall's line of
//   sight, whatever their gap and growth (a far mug seen steeply from above
//   keeps only the middle of its front wall).
// Two objects side by side make a union twice as wide; one behind the other
// is about twice as deep as wide; a small object against a tall one fails
// the tops. Where each default comes from: docs/design/segmentation.md,
// "The halves rule". Lengths in metres, shares and ratios unitless.
struct HalvesRule {
  // Largest gap between the two hulls that still counts as touching; 0
  // turns the rule off.
  float touch_gap_m = 0.0f;
  // The gap may also reach this share of the shorter half's length.
  float gap_share = 0.6f;
  // The two tops (highest point above the plane) may differ by this much...
  float top_tolerance_m = 0.01f;
  // ...or by this share of the taller: noise eats the rim of the front wall
  // first, so its top may be well below the inside's.
  float top_share = 0.45f;
  // The union's minimum-area rectangle may be at most this times as long as
  // the longer half alone.
  float max_growth = 1.5f;
  // ConcavityTowardSensor the farther half must reach (the inside of a wall).
  float min_concavity = 0.03f;
  // The nearer half's concavity must be at most minus this (an outer wall;
  // a box's flat front is not).
  float front_concavity = 0.01f;
  // The farther half must be this much more hollow than the nearer: noise
  // flattens a small front wall's arc, it does not make the two alike.
  float min_contrast = 0.06f;
  // Across the line of sight, this share of the shorter extent must lie
  // within the longer.
  float min_across_overlap = 0.8f;
  // Coincident silhouettes: the union at most (1 + this) times as wide as
  // the wider half across the front wall's line of sight.
  float max_silhouette_excess = 0.1f;
  // ...the narrower half at least this times as wide as the wider.
  float min_silhouette_width_ratio = 0.5f;
  // ...their tops within this share of the taller.
  float silhouette_top_share = 0.2f;
  // ...the union at most this times as deep (along the line of sight) as it
  // is wide; 0 turns the coincident-silhouette test off.
  float max_depth_ratio = 2.0f;
  // ...and the hulls within this times that width of each other.
  float max_gap_ratio = 0.75f;
};

// How hollow a cluster looks from the sensor (at the origin) over a plane
// with normal n: split into thirds across the horizontal line of sight,
// (mean depth of the middle third - mean depth of the outer thirds) /
// width. Positive: the middle is farther (the inside of a mug's back
// wall); negative: nearer (a convex front wall). 0 for fewer than 9 finite
// points or no width.
double ConcavityTowardSensor(const Cloud& cloud, const Eigen::Vector3f& n);
// Pieces below the size limit that may still complete an object: a far
// mug's two halves are each below min_cluster_points, or one half is. The
// objects from index `first` on are such fragments: they merge like any
// cluster, but a group without a member before `first` is kept only when
// it holds at least min_group_points points, and a fragment that merges
// with nothing is dropped.
struct Fragments {
  size_t first = std::numeric_limits<size_t>::max();
  size_t min_group_points = 0;
};
// The cluster of `indices` (positions in `scene`): indices sorted, and its
// finite points in that order.
ObjectCluster ClusterFromIndices(const Cloud& scene, std::vector<int> indices);

// threads: the per-cluster measurements (footprint hull, height, sight
// line, concavity) run on up to that many threads (internal::ParallelFor);
// the result is the same for any count.
std::vector<ObjectCluster> MergeFootprintOverlaps(
    std::vector<ObjectCluster> objects, const Eigen::Vector4f& plane,
    float min_overlap, const HalvesRule& halves = HalvesRule{},
    const Fragments& fragments = Fragments{}, std::size_t threads = 1);

// Area of the intersection of two convex polygons given counter-clockwise
// (as ConvexHull returns them), by Sutherland-Hodgman clipping. 0 when
// either has fewer than 3 vertices.
double ConvexIntersectionArea(const std::vector<Eigen::Vector2d>& a,
                              const std::vector<Eigen::Vector2d>& b);
double PolygonArea(const std::vector<Eigen::Vector2d>& poly);

// Distance between two convex polygons (counter-clockwise, as ConvexHull
// returns them; 1 or 2 vertices are a point or a segment): 0 when they
// touch or overlap, else the shortest vertex-to-edge distance. Infinity
// when either is empty.
double ConvexDistance(const std::vector<Eigen::Vector2d>& a,
                      const std::vector<Eigen::Vector2d>& b);

// Which connected patches of the plane's inliers make up the table.
// Objects standing in a row from the image's bottom edge to the back (with
// their occlusion shadows) cut the table's visible surface into several
// patches; the heaviest alone would leave the objects beyond the cut
// "outside the table". Starting from the heaviest patch, a patch joins when
// it weighs at least min_share of the heaviest and its convex hull lies
// within max_gap_m of the hull of the patches joined so far (repeated
// until nothing joins). Far surfaces that only graze the plane (a box top
// across the room, a strip of wall) stay out by the gap.
// hulls[i]: convex hull of patch i in plane coordinates; weights[i]: the
// points it stands for. Returns the chosen patch ids, heaviest first;
// empty input gives an empty result.
std::vector<size_t> SelectTablePatches(
    const std::vector<std::vector<Eigen::Vector2d>>& hulls,
    const std::vector<long>& weights, double min_share, double max_gap_m);

}  // namespace internal
}  // namespace mugshot
