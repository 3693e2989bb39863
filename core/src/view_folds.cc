#include "view_folds.h"

#include <algorithm>
#include <cmath>

namespace mugshot::internal {

std::vector<uint8_t> TwoFolds(const std::vector<float>& rows, std::size_t dim) {
  if (dim == 0) return {};
  const std::size_t n = rows.size() / dim;
  if (n < kMinViewsForFolds) return {};
  std::vector<float> h(n * dim);
  for (std::size_t i = 0; i < n * dim; ++i) {
    const float v = rows[i];
    h[i] = std::isfinite(v) && v > 0.0f ? std::sqrt(v) : 0.0f;
  }
  auto dist2 = [&](const float* a, const double* c) {
    double d = 0.0;
    for (std::size_t j = 0; j < dim; ++j) {
      const double x = double(a[j]) - c[j];
      d += x * x;
    }
    return d;
  };
  std::vector<double> mean(dim, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < dim; ++j) mean[j] += h[i * dim + j];
  }
  for (double& m : mean) m /= double(n);
  auto farthest = [&](const double* from) {
    std::size_t arg = 0;
    double best = -1.0;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = dist2(&h[i * dim], from);
      if (d > best) {
        best = d;
        arg = i;
      }
    }
    return arg;
  };
  std::vector<double> c[2] = {std::vector<double>(dim), std::vector<double>(dim)};
  const std::size_t a = farthest(mean.data());
  for (std::size_t j = 0; j < dim; ++j) c[0][j] = h[a * dim + j];
  const std::size_t b = farthest(c[0].data());
  for (std::size_t j = 0; j < dim; ++j) c[1][j] = h[b * dim + j];
  std::vector<uint8_t> fold(n, 0);
  for (int step = 0; step < 10; ++step) {
    std::size_t count[2] = {0, 0};
    for (std::size_t i = 0; i < n; ++i) {
      fold[i] = dist2(&h[i * dim], c[1].data()) < dist2(&h[i * dim], c[0].data());
      ++count[fold[i]];
    }
    if (count[0] == 0 || count[1] == 0) return {};
    for (int f = 0; f < 2; ++f) std::fill(c[f].begin(), c[f].end(), 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t j = 0; j < dim; ++j) c[fold[i]][j] += h[i * dim + j];
    }
    for (int f = 0; f < 2; ++f) {
      for (double& x : c[f]) x /= double(count[f]);
    }
  }
  std::size_t ones = 0;
  for (uint8_t f : fold) ones += f;
  if (ones < kMinFoldViews || n - ones < kMinFoldViews) return {};
  return fold;
}

bool LooksLikeSequence(const std::vector<float>& rows, std::size_t dim) {
  if (dim == 0) return false;
  const std::size_t n = rows.size() / dim;
  if (n < kMinViewsForFolds) return false;
  auto dist = [&](std::size_t a, std::size_t b) {
    double d = 0.0;
    for (std::size_t j = 0; j < dim; ++j) {
      const float x = rows[a * dim + j], y = rows[b * dim + j];
      const double sx = std::isfinite(x) && x > 0.0f ? std::sqrt(x) : 0.0;
      const double sy = std::isfinite(y) && y > 0.0f ? std::sqrt(y) : 0.0;
      d += (sx - sy) * (sx - sy);
    }
    return std::sqrt(d);
  };
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  std::vector<double> next, far;
  for (std::size_t i = 0; i + 1 < n; ++i) next.push_back(dist(i, i + 1));
  for (std::size_t i = 0; i < n; ++i) far.push_back(dist(i, (i + n / 2) % n));
  return median(next) < kSequenceRatio * median(far);
}

}  // namespace mugshot::internal
