// One hash key for a voxel cell, shared by the passes that bin a cluster's
// points into cells (connected components, flying pixels). Private to
// mugshot_core.
#pragma once

#include <algorithm>
#include <cstdint>

namespace mugshot::internal {

// 21 bits per axis, offset so that negative cells pack too: +-2^20 cells of
// >= 1 mm leaves is +-1 km, beyond any sensor; cells farther out clamp onto
// the outermost.
inline uint64_t PackCell(int64_t x, int64_t y, int64_t z) {
  constexpr int64_t kHalf = int64_t{1} << 20;
  auto c = [](int64_t v) {
    return static_cast<uint64_t>(
        std::clamp(v + kHalf, int64_t{0}, 2 * kHalf - 1));
  };
  return c(x) | (c(y) << 21) | (c(z) << 42);
}

}  // namespace mugshot::internal
