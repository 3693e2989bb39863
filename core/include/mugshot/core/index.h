// kNN index over VFH descriptors, behind our own interface so FLANN types
// stay out of every header.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "mugshot/core/metrics.h"
#include "mugshot/core/status.h"

namespace mugshot {

struct Neighbor {
  int64_t id = 0;
  float distance = 0.0f;  // HistogramDistance(metric, query, stored)
};

// Holds copies of the added descriptors (the index owns its memory).
//
// Search is exact (a linear scan with the requested metric) while the index
// holds at most Options::exact_search_max descriptors, because at a few
// thousand views that is sub-millisecond and always right. Above it, FLANN
// randomized kd-trees (one per metric family, built on first use and grown
// with addPoints, never fully rebuilt on Add) return approximate results.
//
// Thread-safety: every method may be called concurrently. Search takes a
// shared lock, Add and Remove an exclusive one, so a Search sees the index
// either before or after an Add, never in between, and readers proceed while
// no writer holds the lock.
class VfhIndex {
 public:
  struct Options {
    std::size_t exact_search_max = 20000;
    int kdtree_count = 4;
    int kdtree_checks = 512;
  };

  explicit VfhIndex(int dim);
  VfhIndex(int dim, Options options);
  ~VfhIndex();
  VfhIndex(const VfhIndex&) = delete;
  VfhIndex& operator=(const VfhIndex&) = delete;

  // kInvalidArgument: wrong length or a non-finite/negative value.
  // kAlreadyExists: id already present.
  Status Add(int64_t id, const std::vector<float>& descriptor);
  // kNotFound: no such id.
  Status Remove(int64_t id);

  // Up to k neighbours, nearest first (ties by ascending id). An empty index
  // gives an empty vector. kInvalidArgument: wrong query length, NaN, k == 0.
  StatusOr<std::vector<Neighbor>> Search(const std::vector<float>& query,
                                         std::size_t k, Metric metric) const;

  std::size_t size() const;
  int dim() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mugshot
