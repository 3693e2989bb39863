// Splitting one object's stored views into two viewpoint folds, so that the
// classifier's calibration can ask how far a view lies from the views of its
// object that were *not* taken next to it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace mugshot::internal {

// Objects with fewer views keep plain leave-one-out calibration: halving
// five views leaves too few to say what a typical match costs.
inline constexpr std::size_t kMinViewsForFolds = 10;
// Each fold holds at least this many views, otherwise there is no split.
inline constexpr std::size_t kMinFoldViews = 3;

// Two-means of `rows` (n rows of `dim` non-negative values, row-major) in
// the Hellinger space (element-wise square roots, Euclidean distance):
// seeds are the row farthest from the mean and the row farthest from that
// one (lowest index on ties), then ten Lloyd steps. Returns one fold (0 or
// 1) per row, or an empty vector when n < kMinViewsForFolds or a fold would
// hold fewer than kMinFoldViews rows. Consecutive frames of a turntable or
// of a robot's approach land in one fold; two camera elevations in two.
// Deterministic (no seed), O(n dim); thread-safe. NaN rows count as zero.
std::vector<uint8_t> TwoFolds(const std::vector<float>& rows, std::size_t dim);

// True when `rows` (in upload order, same layout and distance as TwoFolds)
// are frames of a sequence: the median distance between consecutive rows is
// below kSequenceRatio x the median distance between rows half the set
// apart. A turntable or a robot's approach uploads near copies one after
// another; views taken at random poses are as far from the next as from any
// other, and leave-one-out already calibrates them for a new viewpoint.
// False for fewer than kMinViewsForFolds rows. O(n dim); thread-safe.
inline constexpr double kSequenceRatio = 0.5;
bool LooksLikeSequence(const std::vector<float>& rows, std::size_t dim);

}  // namespace mugshot::internal
