// Fork-join loops of mugshot_core. Private to mugshot_core.
//
// ParallelChunks serves the one-off bulk passes (index list build,
// calibration) that run while nothing else is: at a 100k-view cold start
// they are seconds of independent work, and the machine's other core sat
// idle. ParallelFor serves one request's per-object work (descriptors of a
// scene's clusters), whose items differ in cost and whose thread budget the
// caller decides (a server with idle workers lends them, a busy one does
// not).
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
  // Read once (glibc parses /sys/devices/system/cpu/online per call).
  static const unsigned hw = std::thread::hardware_concurrency();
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

// Contract: ParallelFor(n, threads, fn, stop) calls fn(i) at most once for
// each i in [0, n), on up to `threads` threads: the calling thread and
// threads - 1 short-lived std::threads (fewer when n is smaller, or when no
// thread can be had). Each thread claims the next unclaimed index, so items
// of uneven cost balance; which thread runs an item is unspecified, so fn
// must write its result to a slot of its own (results are then in index
// order whatever the thread count). fn returns false to stop the loop:
// items not yet claimed are skipped, running ones finish. stop() is polled
// on the calling thread only, before each item that thread claims while
// any is left (it may
// hold state that is not thread-safe, e.g. a server call's context); true
// stops the loop likewise. Returns the number of items fn was called for;
// items were skipped iff that is < n. An exception from fn stops the loop
// and is rethrown here (the one of the lowest index) after all threads have
// joined. threads <= 1 runs everything inline, in order.
template <typename Fn, typename Stop>
std::size_t ParallelFor(std::size_t n, std::size_t threads, Fn&& fn,
                        Stop&& stop) {
  std::atomic<std::size_t> next{0};
  std::atomic<std::size_t> called{0};
  std::atomic<bool> stopped{false};
  std::vector<std::exception_ptr> errors(n);
  auto run = [&](bool caller) {
    for (;;) {
      if (stopped.load(std::memory_order_acquire)) return;
      if (caller) {
        // No poll once everything is claimed: the work is done.
        if (next.load(std::memory_order_relaxed) >= n) return;
        if (stop()) {
          stopped.store(true, std::memory_order_release);
          return;
        }
      }
      const std::size_t i = next.fetch_add(1, std::memory_order_relaxed);
      if (i >= n) return;
      called.fetch_add(1, std::memory_order_relaxed);
      bool go = false;
      try {
        go = fn(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
      if (!go) stopped.store(true, std::memory_order_release);
    }
  };
  const std::size_t helpers =
      threads <= 1 || n <= 1 ? 0 : std::min(threads, n) - 1;
  std::vector<std::thread> pool;
  pool.reserve(helpers);
  try {
    for (std::size_t t = 0; t < helpers; ++t) pool.emplace_back(run, false);
  } catch (const std::system_error&) {
    // Fewer helpers: the calling thread claims the rest.
  }
  run(true);
  for (std::thread& t : pool) t.join();
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  return called.load();
}

}  // namespace internal
}  // namespace mugshot
