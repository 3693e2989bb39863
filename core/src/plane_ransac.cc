// Ransac and RefitPlane (plane_ransac.h).

#include "plane_ransac.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

namespace mugshot {
namespace internal {
namespace {

// RANSAC's stopping rule, PCL's: enough iterations for this confidence.
constexpr double kRansacConfidence = 0.99;
// Hypotheses are scored in blocks of this many points and abandoned once the
// rest of the points cannot lift them above the best one.
constexpr int kRansacBlock = 128;

// Four lanes of GCC/Clang vector extensions (SSE2 on baseline x86-64),
// for Ransac's scoring loop.
using RansacV4f = float __attribute__((vector_size(16)));
using RansacV4i = int32_t __attribute__((vector_size(16)));
using RansacV4d = double __attribute__((vector_size(32)));

}  // namespace

// Plane through the largest weight of points within thr, hypotheses from
// random triples. Iterations stop as PCL's RandomSampleConsensus stops
// (enough for kRansacConfidence given the best inlier share so far), at
// most max_iterations.
bool Ransac(const std::vector<Eigen::Vector3f>& pts,
            const std::vector<float>& weight, float thr, int max_iterations,
            std::mt19937* rng, Eigen::Vector4f* out) {
  const int n = static_cast<int>(pts.size());
  if (n < 3) return false;
  const int blocks = (n + kRansacBlock - 1) / kRansacBlock;
  std::vector<double> rest(blocks + 1, 0.0);  // weight of blocks >= b
  for (int b = blocks - 1; b >= 0; --b) {
    double sum = 0;
    for (int k = b * kRansacBlock; k < std::min(n, (b + 1) * kRansacBlock);
         ++k) {
      sum += weight[k];
    }
    rest[b] = rest[b + 1] + sum;
  }
  // The points one array per axis, padded to whole blocks with NaN (never
  // within thr), so that a hypothesis is scored four points at a time, the
  // bulk of the plane search. Each lane computes the per-point test
  // |n.x * x + (n.y * y + n.z * z) + d| <= thr in float (Eigen's order for
  // a 3-vector dot), and the weights of the inliers are summed in double,
  // where a sum of up to kRansacSamplePixels float z^2 (z above 2 cm) is
  // exact in any order: scores, and so the chosen plane, are those of a
  // point-by-point loop.
  static_assert(kRansacBlock % 4 == 0);
  const std::size_t padded = static_cast<std::size_t>(blocks) * kRansacBlock;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<float> xs(padded, nan), ys(padded, nan), zs(padded, nan),
      ws(padded, 0.0f);
  for (int k = 0; k < n; ++k) {
    xs[k] = pts[k].x();
    ys[k] = pts[k].y();
    zs[k] = pts[k].z();
    ws[k] = weight[k];
  }
  auto load = [](const float* p) {
    RansacV4f v;
    std::memcpy(&v, p, sizeof(v));
    return v;
  };
  const RansacV4i abs_mask = RansacV4i{} + 0x7fffffff;
  const RansacV4f th = RansacV4f{} + thr;
  std::uniform_int_distribution<int> pick(0, n - 1);
  double best_score = -1;
  double needed = max_iterations;
  int iterations = 0, skipped = 0;
  const int max_skipped = 10 * max_iterations;
  while (iterations < max_iterations && iterations < needed &&
         skipped < max_skipped) {
    const int i0 = pick(*rng), i1 = pick(*rng), i2 = pick(*rng);
    Eigen::Vector3f nrm = (pts[i1] - pts[i0]).cross(pts[i2] - pts[i0]);
    const float len = nrm.norm();
    if (i0 == i1 || i0 == i2 || i1 == i2 || !(len > 1e-12f)) {
      ++skipped;
      continue;
    }
    ++iterations;
    nrm /= len;
    const float d = -nrm.dot(pts[i0]);
    const RansacV4f vx = RansacV4f{} + nrm.x(), vy = RansacV4f{} + nrm.y(),
                    vz = RansacV4f{} + nrm.z(), vd = RansacV4f{} + d;
    double score = 0;
    int count = 0;
    bool abandoned = false;
    for (int b = 0; b < blocks && !abandoned; ++b) {
      RansacV4d sum{};
      RansacV4i inside{};
      for (std::size_t k = static_cast<std::size_t>(b) * kRansacBlock,
                       end = k + kRansacBlock;
           k < end; k += 4) {
        const RansacV4f dist =
            vx * load(&xs[k]) + (vy * load(&ys[k]) + vz * load(&zs[k])) + vd;
        const RansacV4f a = (RansacV4f)((RansacV4i)dist & abs_mask);
        const RansacV4i in = a <= th;  // -1 where inside, NaN never is
        const RansacV4f w = (RansacV4f)((RansacV4i)load(&ws[k]) & in);
        sum += __builtin_convertvector(w, RansacV4d);
        inside -= in;
      }
      score += (sum[0] + sum[1]) + (sum[2] + sum[3]);
      count += inside[0] + inside[1] + inside[2] + inside[3];
      abandoned = score + rest[b + 1] <= best_score;
    }
    if (abandoned || score <= best_score) continue;
    best_score = score;
    *out = Eigen::Vector4f(nrm.x(), nrm.y(), nrm.z(), d);
    const double share = static_cast<double>(count) / n;
    const double p_all = share * share * share;
    if (p_all >= 1.0) {
      needed = 0;
    } else if (p_all > 0.0) {
      needed = std::log(1.0 - kRansacConfidence) / std::log(1.0 - p_all);
    }
  }
  return best_score > 0;
}

// Least-squares plane of the points (smallest principal axis through their
// mean), as PCL's optimizeModelCoefficients computes it on voxels: each
// pixel weighted by its footprint z^2, so that the fit, like the voxel
// grid's, weighs the surface by area rather than by pixel count.
Eigen::Vector4f RefitPlane(const std::vector<Eigen::Vector3f>& pts,
                           const std::vector<int>& which) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double total = 0;
  for (int i : which) {
    const double w = static_cast<double>(pts[i].z()) * pts[i].z();
    mean += w * pts[i].cast<double>();
    total += w;
  }
  mean /= total;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : which) {
    const double w = static_cast<double>(pts[i].z()) * pts[i].z();
    const Eigen::Vector3d q = pts[i].cast<double>() - mean;
    cov += w * q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(cov);
  const Eigen::Vector3d n = eig.eigenvectors().col(0);
  return Eigen::Vector4d(n.x(), n.y(), n.z(), -n.dot(mean)).cast<float>();
}

}  // namespace internal
}  // namespace mugshot
