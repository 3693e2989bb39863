// Must NOT compile under clang -Wthread-safety -Werror: deploy/thread_safety.sh
// checks that it fails, so a build in which the analysis has silently
// stopped working (macros expanding to nothing, a flag lost) cannot pass.
#include "sync.h"

namespace {

struct Guarded {
  mugshot::internal::WriterPriorityMutex mu;
  int value GUARDED_BY(mu) = 0;

  int ReadWithoutTheLock() { return value; }
  void WriteUnderASharedLock() {
    mugshot::internal::ReaderLock lock(&mu);
    value = 1;
  }
};

}  // namespace

int main() {
  Guarded g;
  g.WriteUnderASharedLock();
  return g.ReadWithoutTheLock();
}
