// Seeded random normalised histograms for index and classifier tests. The
// caller owns the engine (tests seed it with a constant, never the clock).
#pragma once

#include <cmath>
#include <cstddef>
#include <random>
#include <vector>

#include "mugshot/core/descriptor.h"

namespace mugshot::testing {

using Hist = std::vector<float>;

// Gamma(0.5)-distributed bins, strictly positive, summing to 1.
inline Hist RandomHistogram(std::mt19937& rng, int dim = kVfhBins) {
  std::gamma_distribution<float> g(0.5f, 1.0f);
  Hist h(dim);
  double sum = 0.0;
  for (float& v : h) {
    v = g(rng) + 1e-6f;
    sum += v;
  }
  for (float& v : h) v = static_cast<float>(v / sum);
  return h;
}

// Near `center`: multiplicative noise, renormalised. Low intrinsic
// dimension, like views of a few objects.
inline Hist Perturb(const Hist& center, std::mt19937& rng, float spread) {
  std::normal_distribution<float> n(0.0f, spread);
  Hist h(center.size());
  double sum = 0.0;
  for (std::size_t i = 0; i < h.size(); ++i) {
    h[i] = center[i] * std::exp(n(rng)) + 1e-7f;
    sum += h[i];
  }
  for (float& v : h) v = static_cast<float>(v / sum);
  return h;
}

}  // namespace mugshot::testing
