// DropBackground / internal::LabelComponents against a brute-force
// component search, and on the failure it exists for: a mask that bleeds
// onto the background behind the object.
#include "cluster_filter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

#include "mask_points.h"
#include "mugshot/core/segmentation.h"

namespace mugshot {
namespace {

using testing::AddCap;
constexpr auto P = testing::GreyPoint;

TEST(ClusterFilterTest, DropsTheBackgroundAMaskBleedsInto) {
  Cloud c;
  AddCap(&c, 0.0f, 0.0f, 0.7f);
  const std::size_t object = c.size();
  // A ring of wall pixels 0.43 m behind the silhouette, as in wrgbd masks.
  for (float a = 0.0f; a < 6.28f; a += 0.01f) {
    c.push_back(P(0.045f * std::cos(a), 0.045f * std::sin(a), 1.13f));
  }
  Point nan = P(0, 0, 0);
  nan.x = std::numeric_limits<float>::quiet_NaN();
  c.push_back(nan);
  std::vector<int> idx;
  Cloud::Ptr kept = DropBackground(c, SegmentationOptions(), &idx);
  ASSERT_EQ(idx.size(), object);
  ASSERT_EQ(kept->size(), object);
  for (std::size_t i = 0; i < object; ++i) EXPECT_EQ(idx[i], int(i));
  for (const Point& p : *kept) EXPECT_LT(p.z, 0.71f);
}

TEST(ClusterFilterTest, KeepsPartsBesideOrInFrontOfTheSurface) {
  // A glass's bowl, and its base 5 cm lower and 2 cm nearer, not touching.
  Cloud c;
  AddCap(&c, 0.0f, 0.0f, 0.7f);
  const std::size_t bowl = c.size();
  // Both parts are surfaces sampled as densely as the bowl (1 mm), so the
  // flying-pixel filter keeps them.
  for (float u = -0.02f; u <= 0.02f; u += 0.001f) {
    for (float v = 0.055f; v <= 0.065f; v += 0.001f) c.push_back(P(u, v, 0.68f));
  }
  // A blob beside it at the same range, as in a kitchen cluster.
  for (float u = 0.0f; u < 0.01f; u += 0.001f) {
    for (float v = 0.0f; v < 0.01f; v += 0.001f) {
      c.push_back(P(0.1f + u, v, 0.7f));
    }
  }
  EXPECT_EQ(DropBackground(c, SegmentationOptions())->size(), c.size());
  // Moved behind the bowl's farthest point, the base is background.
  for (std::size_t i = bowl; i < c.size(); ++i) c[i].z += 0.2f;
  EXPECT_EQ(DropBackground(c, SegmentationOptions())->size(), bowl);
}

// Brute force: union of every pair of voxel centroids within tolerance;
// returns the sorted point indices of the component holding point `of`.
std::vector<int> BruteForce(const Cloud& c, float tol, int of) {
  const double leaf = 0.5 * tol;
  std::vector<std::array<long, 3>> cell(c.size());
  std::vector<int> finite;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (!std::isfinite(c[i].x)) continue;
    finite.push_back(int(i));
    cell[i] = {long(std::floor(c[i].x / leaf)), long(std::floor(c[i].y / leaf)),
               long(std::floor(c[i].z / leaf))};
  }
  // Voxels as lists of points.
  std::vector<std::array<long, 3>> keys;
  std::vector<std::vector<int>> members;
  for (int i : finite) {
    auto it = std::find(keys.begin(), keys.end(), cell[i]);
    if (it == keys.end()) {
      keys.push_back(cell[i]);
      members.push_back({i});
    } else {
      members[it - keys.begin()].push_back(i);
    }
  }
  const std::size_t nv = keys.size();
  std::vector<std::array<double, 3>> cen(nv, {0, 0, 0});
  for (std::size_t v = 0; v < nv; ++v) {
    for (int i : members[v]) {
      cen[v][0] += c[i].x;
      cen[v][1] += c[i].y;
      cen[v][2] += c[i].z;
    }
    for (double& x : cen[v]) x /= double(members[v].size());
  }
  std::vector<int> comp(nv);
  std::iota(comp.begin(), comp.end(), 0);
  bool changed = true;
  while (changed) {
    changed = false;
    for (std::size_t a = 0; a < nv; ++a) {
      for (std::size_t b = 0; b < nv; ++b) {
        double d2 = 0;
        for (int k = 0; k < 3; ++k) d2 += (cen[a][k] - cen[b][k]) * (cen[a][k] - cen[b][k]);
        if (d2 <= double(tol) * tol && comp[a] != comp[b]) {
          comp[a] = comp[b] = std::min(comp[a], comp[b]);
          changed = true;
        }
      }
    }
  }
  int want = -1;
  for (std::size_t v = 0; v < nv; ++v) {
    if (std::find(members[v].begin(), members[v].end(), of) != members[v].end())
      want = comp[v];
  }
  std::vector<int> out;
  for (std::size_t v = 0; v < nv; ++v) {
    if (comp[v] == want) out.insert(out.end(), members[v].begin(), members[v].end());
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(ClusterFilterTest, AgreesWithBruteForceOnRandomBlobs) {
  std::mt19937 rng(20261221);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (int trial = 0; trial < 20; ++trial) {
    Cloud c;
    const int blobs = 1 + trial % 4;
    for (int b = 0; b < blobs; ++b) {
      const float cx = 0.05f * b * (trial % 3), cy = 0.02f * b, cz = 0.8f;
      const float spread = 0.004f + 0.002f * (trial % 5);
      const int n = 40 + 37 * ((trial + b) % 5);
      for (int i = 0; i < n; ++i) {
        c.push_back(P(cx + spread * g(rng), cy + spread * g(rng),
                      cz + spread * g(rng)));
      }
    }
    const float tol = 0.01f + 0.005f * (trial % 3);
    const internal::ComponentLabels labels = internal::LabelComponents(c, tol);
    ASSERT_EQ(labels.label.size(), c.size());
    int total = 0;
    for (int n : labels.points) total += n;
    EXPECT_EQ(total, int(c.size()));
    // Every point's component is the brute-force one, and components are
    // numbered by their first point.
    int next = 0;
    for (std::size_t i = 0; i < c.size(); ++i) {
      if (labels.label[i] == next) {
        std::vector<int> mine;
        for (std::size_t j = 0; j < c.size(); ++j) {
          if (labels.label[j] == next) mine.push_back(int(j));
        }
        EXPECT_EQ(mine, BruteForce(c, tol, int(i))) << "trial " << trial;
        EXPECT_EQ(int(mine.size()), labels.points[next]);
        ++next;
      }
      EXPECT_LT(labels.label[i], next) << "trial " << trial << " point " << i;
    }
    EXPECT_EQ(next, int(labels.points.size()));
  }
}

TEST(ClusterFilterTest, DegenerateInputs) {
  Cloud empty;
  EXPECT_TRUE(internal::WithoutBackground(empty, 0.015f).empty());
  EXPECT_TRUE(DropBackground(empty, SegmentationOptions())->empty());
  // A million coincident points are one voxel: all kept, in linear time.
  Cloud same;
  same.resize(1000000, P(0.1f, 0.2f, 0.9f));
  EXPECT_EQ(internal::WithoutBackground(same, 0.015f).size(), 1000000u);
  // A bad tolerance keeps every finite point rather than guessing.
  Cloud two;
  two.push_back(P(0, 0, 1));
  two.push_back(P(0, 0, 5));
  EXPECT_EQ(internal::WithoutBackground(two, 0.0f), (std::vector<int>{0, 1}));
  EXPECT_EQ(internal::WithoutBackground(
                two, std::numeric_limits<float>::quiet_NaN()),
            (std::vector<int>{0, 1}));
  // Equal components: the first is the surface; the one behind it goes,
  // one in front of it stays.
  EXPECT_EQ(internal::WithoutBackground(two, 0.015f), (std::vector<int>{0}));
  std::swap(two[0], two[1]);
  EXPECT_EQ(internal::WithoutBackground(two, 0.015f), (std::vector<int>{0, 1}));
}

}  // namespace
}  // namespace mugshot
