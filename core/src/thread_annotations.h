// Clang's thread-safety attributes (https://clang.llvm.org/docs/
// ThreadSafetyAnalysis.html), as LevelDB's port/thread_annotations.h spells
// them. Under clang with -Wthread-safety (the fuzz build, deploy/fuzz.sh,
// compiles core with it as an error) a member marked GUARDED_BY(mu_) that is
// touched without mu_ held fails the build; under other compilers the macros
// expand to nothing.
//
// libstdc++'s std::mutex and std::shared_mutex carry no annotations, so the
// analysis sees only the capabilities of sync.h; members guarded by a raw
// std::mutex are not checked.

#ifndef MUGSHOT_CORE_SRC_THREAD_ANNOTATIONS_H_
#define MUGSHOT_CORE_SRC_THREAD_ANNOTATIONS_H_

#if defined(__clang__)
#define MUGSHOT_THREAD_ANNOTATION(x) __attribute__((x))
#else
#define MUGSHOT_THREAD_ANNOTATION(x)
#endif

#ifndef CAPABILITY
#define CAPABILITY(x) MUGSHOT_THREAD_ANNOTATION(capability(x))
#endif
#ifndef SCOPED_CAPABILITY
#define SCOPED_CAPABILITY MUGSHOT_THREAD_ANNOTATION(scoped_lockable)
#endif
#ifndef GUARDED_BY
#define GUARDED_BY(x) MUGSHOT_THREAD_ANNOTATION(guarded_by(x))
#endif
#ifndef PT_GUARDED_BY
#define PT_GUARDED_BY(x) MUGSHOT_THREAD_ANNOTATION(pt_guarded_by(x))
#endif
#ifndef ACQUIRE
#define ACQUIRE(...) MUGSHOT_THREAD_ANNOTATION(acquire_capability(__VA_ARGS__))
#endif
#ifndef ACQUIRE_SHARED
#define ACQUIRE_SHARED(...) \
  MUGSHOT_THREAD_ANNOTATION(acquire_shared_capability(__VA_ARGS__))
#endif
#ifndef RELEASE
#define RELEASE(...) MUGSHOT_THREAD_ANNOTATION(release_capability(__VA_ARGS__))
#endif
#ifndef RELEASE_SHARED
#define RELEASE_SHARED(...) \
  MUGSHOT_THREAD_ANNOTATION(release_shared_capability(__VA_ARGS__))
#endif
#ifndef REQUIRES
#define REQUIRES(...) MUGSHOT_THREAD_ANNOTATION(requires_capability(__VA_ARGS__))
#endif
#ifndef REQUIRES_SHARED
#define REQUIRES_SHARED(...) \
  MUGSHOT_THREAD_ANNOTATION(requires_shared_capability(__VA_ARGS__))
#endif
#ifndef EXCLUDES
#define EXCLUDES(...) MUGSHOT_THREAD_ANNOTATION(locks_excluded(__VA_ARGS__))
#endif
#ifndef NO_THREAD_SAFETY_ANALYSIS
#define NO_THREAD_SAFETY_ANALYSIS MUGSHOT_THREAD_ANNOTATION(no_thread_safety_analysis)
#endif

#endif  // MUGSHOT_CORE_SRC_THREAD_ANNOTATIONS_H_
