// The organized path's plane fit (organized_planes.cc): RANSAC over
// weighted points with SIMD scoring, and the least-squares refit of a
// plane to its inliers. (The voxel path fits with PCL's
// RandomSampleConsensus; these reproduce its stopping rule and its refit
// on pixel samples.) Private to mugshot_core.
//
// Contract: pure functions of their arguments (Ransac draws from the
// caller's generator), safe to call concurrently on distinct data. Lengths
// in metres; the points must be finite.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <random>
#include <vector>

namespace mugshot {
namespace internal {

// Hypotheses are scored on at most this many samples (an even subsample,
// FitCandidatesOrganized); up to this many points, Ransac's scores do not
// depend on the order in which it sums them.
constexpr size_t kRansacSamplePixels = 2000;

// Plane through the largest weight of points within thr, hypotheses from
// random triples. Iterations stop as PCL's RandomSampleConsensus stops
// (enough for kRansacConfidence given the best inlier share so far), at
// most max_iterations. weight[i] is pts[i]'s; *out gets the plane (unit
// normal), and false means no hypothesis (fewer than 3 points, or only
// degenerate triples) holds any weight.
bool Ransac(const std::vector<Eigen::Vector3f>& pts,
            const std::vector<float>& weight, float thr, int max_iterations,
            std::mt19937* rng, Eigen::Vector4f* out);

// Least-squares plane of the points (smallest principal axis through their
// mean), as PCL's optimizeModelCoefficients computes it on voxels: each
// pixel weighted by its footprint z^2, so that the fit, like the voxel
// grid's, weighs the surface by area rather than by pixel count.
Eigen::Vector4f RefitPlane(const std::vector<Eigen::Vector3f>& pts,
                           const std::vector<int>& which);

}  // namespace internal
}  // namespace mugshot
