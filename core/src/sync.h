// Annotated locks for core: a plain Mutex, and the WriterPriorityMutex that
// ModelSet and VfhIndex share, each with its RAII guards. The annotations
// (thread_annotations.h) let clang check every GUARDED_BY member.

#ifndef MUGSHOT_CORE_SRC_SYNC_H_
#define MUGSHOT_CORE_SRC_SYNC_H_

#include <mutex>
#include <shared_mutex>

#include "thread_annotations.h"

namespace mugshot::internal {

// An exclusive lock: std::mutex, visible to the thread-safety analysis.
// Not recursive; not copyable or movable.
class CAPABILITY("mutex") Mutex {
 public:
  Mutex() = default;
  Mutex(const Mutex&) = delete;
  Mutex& operator=(const Mutex&) = delete;

  void Lock() ACQUIRE() { mu_.lock(); }
  void Unlock() RELEASE() { mu_.unlock(); }

 private:
  std::mutex mu_;
};

// Holds a Mutex for its scope.
class SCOPED_CAPABILITY MutexLock {
 public:
  explicit MutexLock(Mutex* mu) ACQUIRE(mu) : mu_(mu) { mu_->Lock(); }
  ~MutexLock() RELEASE() { mu_->Unlock(); }
  MutexLock(const MutexLock&) = delete;
  MutexLock& operator=(const MutexLock&) = delete;

 private:
  Mutex* const mu_;
};

// A reader-writer lock that lets a waiting writer in before any reader that
// arrives after it. glibc's rwlock prefers readers, so under a steady stream
// of searches (each one short, but always one in flight) a plain
// std::shared_mutex would starve Add and Remove for as long as the stream
// lasts. A writer holds the turnstile while it waits for the rwlock, and
// lets it go once it has the rwlock; a reader passes through the turnstile
// before it takes its shared lock, so it queues behind a waiting writer.
// Readers that already hold the shared lock finish first: the writer waits
// for them, never the other way round. Not recursive in either mode: a
// thread holding it shared that asks again can deadlock behind a waiting
// writer. Thread-safe; not copyable or movable.
class CAPABILITY("mutex") WriterPriorityMutex {
 public:
  WriterPriorityMutex() = default;
  WriterPriorityMutex(const WriterPriorityMutex&) = delete;
  WriterPriorityMutex& operator=(const WriterPriorityMutex&) = delete;

  void Lock() ACQUIRE() {
    std::lock_guard<std::mutex> gate(turnstile_);
    mu_.lock();
  }
  void Unlock() RELEASE() { mu_.unlock(); }
  void LockShared() ACQUIRE_SHARED() {
    { std::lock_guard<std::mutex> pass(turnstile_); }
    mu_.lock_shared();
  }
  void UnlockShared() RELEASE_SHARED() { mu_.unlock_shared(); }

 private:
  std::mutex turnstile_;
  std::shared_mutex mu_;
};

// Holds a WriterPriorityMutex exclusively for its scope.
class SCOPED_CAPABILITY WriterLock {
 public:
  explicit WriterLock(WriterPriorityMutex* mu) ACQUIRE(mu) : mu_(mu) {
    mu_->Lock();
  }
  ~WriterLock() RELEASE() { mu_->Unlock(); }
  WriterLock(const WriterLock&) = delete;
  WriterLock& operator=(const WriterLock&) = delete;

 private:
  WriterPriorityMutex* const mu_;
};

// Holds a WriterPriorityMutex shared for its scope.
class SCOPED_CAPABILITY ReaderLock {
 public:
  explicit ReaderLock(WriterPriorityMutex* mu) ACQUIRE_SHARED(mu) : mu_(mu) {
    mu_->LockShared();
  }
  ~ReaderLock() RELEASE() { mu_->UnlockShared(); }
  ReaderLock(const ReaderLock&) = delete;
  ReaderLock& operator=(const ReaderLock&) = delete;

 private:
  WriterPriorityMutex* const mu_;
};

}  // namespace mugshot::internal

#endif  // MUGSHOT_CORE_SRC_SYNC_H_
