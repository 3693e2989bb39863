// Cancellation of a long computation from inside its loops, without
// threading a flag through every helper.
//
// ScopedCancel installs a hook (e.g. "the request's deadline has passed")
// for the calling thread; PollCancel(), called in long loops, throws
// internal::Cancelled once the hook says so. The public entry point that
// installed the hook catches it and returns kDeadlineExceeded, so the
// exception never leaves the library. The hook is thread-local: on any
// other thread (a helper of a parallel pass) PollCancel does nothing, so a
// helper never throws and never calls the hook, which the caller need not
// make thread-safe. PollCancel asks the hook only every kPollStride calls,
// so it costs a counter increment in a tight loop.
#pragma once

#include <functional>

namespace mugshot::internal {

struct Cancelled {};

inline constexpr unsigned kPollStride = 1024;

struct CancelState {
  const std::function<bool()>* hook = nullptr;
  unsigned calls = 0;
};

inline CancelState& ThreadCancelState() {
  thread_local CancelState state;
  return state;
}

// Throws Cancelled when the installed hook says so (checked every
// kPollStride calls). No hook installed: a no-op.
inline void PollCancel() {
  CancelState& s = ThreadCancelState();
  if (s.hook == nullptr) return;
  if (++s.calls % kPollStride != 0) return;
  if ((*s.hook)()) throw Cancelled{};
}

// Asks the hook now, whatever the stride (between the passes of a
// pipeline).
inline void CheckCancel() {
  CancelState& s = ThreadCancelState();
  if (s.hook != nullptr && (*s.hook)()) throw Cancelled{};
}

// Installs `hook` for this thread until destroyed. An empty hook keeps the
// enclosing scope's, if any; a non-empty one replaces it while it lives.
// The hook must outlive the scope.
class ScopedCancel {
 public:
  explicit ScopedCancel(const std::function<bool()>& hook)
      : saved_(ThreadCancelState()) {
    if (hook) {
      ThreadCancelState().hook = &hook;
      ThreadCancelState().calls = 0;
    }
  }
  ~ScopedCancel() { ThreadCancelState() = saved_; }
  ScopedCancel(const ScopedCancel&) = delete;
  ScopedCancel& operator=(const ScopedCancel&) = delete;

 private:
  CancelState saved_;
};

}  // namespace mugshot::internal
