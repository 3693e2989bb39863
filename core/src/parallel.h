// A fork-join loop for the one-off bulk passes of mugshot_core (index list
// build, calibration) that run while nothing else is: at a 100k-view cold
// start they are seconds of independent work, and the machine's other core
// sat idle. Private to mugshot_core.
//
// Contract: ParallelChunks(n, min_chunk, fn) splits [0, n) into contiguous
// chunks, in order, and calls fn(chunk, begin, end) once per chunk, the
// first chunk on the calling thread and the others on short-lived
// std::threads; it returns when all have finished. Chunk c covers an
// earlier range than chunk c + 1, so per-chunk results concatenated in
// chunk order equal a serial pass. Work below 2 * min_chunk items, or a
// single hardware thread, runs inline as one chunk. fn must be safe to run
// concurrently with itself on disjoint ranges. An exception thrown by any
// chunk is rethrown here (the first by chunk order) after all have joined.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <system_error>
#include <thread>
#include <vector>

namespace mugshot {
namespace internal {

// Tests pin the thread count with this (0 = the hardware's); they compare
// a serial pass with a parallel one.
inline std::atomic<std::size_t>& BulkThreadsOverride() {
  static std::atomic<std::size_t> threads{0};
  return threads;
}

// At most 4: the passes are memory-bound beyond that.
inline std::size_t BulkThreads() {
  const std::size_t pinned = BulkThreadsOverride().load();
  if (pinned > 0) return pinned;
  const unsigned hw = std::thread::hardware_concurrency();
  return std::clamp<std::size_t>(hw == 0 ? 1 : hw, 1, 4);
}

// Number of chunks ParallelChunks will use for n items.
inline std::size_t ChunkCount(std::size_t n, std::size_t min_chunk) {
  if (min_chunk == 0) min_chunk = 1;
  return std::max<std::size_t>(1, std::min(BulkThreads(), n / min_chunk));
}

template <typename Fn>
void ParallelChunks(std::size_t n, std::size_t min_chunk, Fn&& fn) {
  const std::size_t chunks = ChunkCount(n, min_chunk);
  if (chunks <= 1) {
    fn(std::size_t{0}, std::size_t{0}, n);
    return;
  }
  std::vector<std::exception_ptr> errors(chunks);
  auto run = [&](std::size_t c) {
    const std::size_t begin = n * c / chunks, end = n * (c + 1) / chunks;
    try {
      fn(c, begin, end);
    } catch (...) {
      errors[c] = std::current_exception();
    }
  };
  std::vector<std::thread> threads;
  threads.reserve(chunks - 1);
  std::size_t started = 1;
  try {
    for (; started < chunks; ++started) threads.emplace_back(run, started);
  } catch (const std::system_error&) {
    // No thread to be had: the rest runs here.
  }
  for (std::size_t c = started; c < chunks; ++c) run(c);
  run(0);
  for (std::thread& t : threads) t.join();
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}

}  // namespace internal
}  // namespace mugshot
