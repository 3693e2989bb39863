// The colour descriptor (ComputeColorHistogram in descriptors.h): one
// histogram per channel of RGB or of chromaticity and intensity.
#include <algorithm>
#include <cstddef>
#include <vector>

#include "descriptor_common.h"
#include "mugshot/core/descriptors.h"

namespace mugshot {

std::vector<float> ComputeColorHistogram(const Cloud& cluster, int bins,
                                         ColorSpace space) {
  if (bins <= 0) return {};
  std::vector<double> counts(3 * static_cast<std::size_t>(bins), 0.0);
  double n = 0.0;
  for (const auto& p : cluster) {
    if (!internal::IsFinite(p)) continue;
    const int r = p.r, g = p.g, b = p.b;
    int c[3];
    if (space == ColorSpace::kRgb) {
      // [0, 256) split into equal bins; integer maths keeps 255 in the top
      // bin and 0 in the bottom one exactly.
      c[0] = r * bins / 256;
      c[1] = g * bins / 256;
      c[2] = b * bins / 256;
    } else {
      // Integer ratios make the chromaticity bins exactly invariant to a
      // brightness scale. Black has no chromaticity: count it as neutral.
      const int sum = r + g + b;
      const int s = sum > 0 ? sum : 3;
      const int rr = sum > 0 ? r : 1, gg = sum > 0 ? g : 1;
      c[0] = std::min(rr * bins / s, bins - 1);
      c[1] = std::min(gg * bins / s, bins - 1);
      c[2] = sum * bins / (3 * 256);
    }
    for (int k = 0; k < 3; ++k) counts[k * bins + c[k]] += 1.0;
    n += 1.0;
  }
  std::vector<float> out(counts.size(), 0.0f);
  if (n == 0.0) return out;
  for (std::size_t i = 0; i < counts.size(); ++i) {
    out[i] = static_cast<float>(counts[i] / n);
  }
  return out;
}

}  // namespace mugshot
