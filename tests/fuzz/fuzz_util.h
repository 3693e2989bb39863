// Shared helpers for the libFuzzer entry points in tests/fuzz.
//
// Every fuzzer reads a few parameter bytes (codec, dimensions, ...) from the
// front of the input and hands the rest to the parser, so that one corpus
// file carries both the payload and the values the caller would declare for
// it. The entry points are plain functions: the libFuzzer build links them
// with -fsanitize=fuzzer, the normal build with replay_main.cc, which runs
// the committed regressions through exactly the same code.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string_view>

namespace mugshot::fuzz {

// Consumes little-endian integers from the front; past the end it yields
// zeros, so that every input, even the empty one, is a valid parameter set.
class Input {
 public:
  Input(const uint8_t* data, size_t size) : p_(data), n_(size) {}
  uint8_t U8() {
    if (n_ == 0) return 0;
    --n_;
    return *p_++;
  }
  uint16_t U16() { return static_cast<uint16_t>(U8() | (U8() << 8)); }
  uint32_t U32() {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= uint32_t{U8()} << (8 * i);
    return v;
  }
  float F32() {
    const uint32_t bits = U32();
    float f;
    std::memcpy(&f, &bits, 4);
    return f;
  }
  std::string_view Rest() {
    std::string_view s(reinterpret_cast<const char*>(p_), n_);
    p_ += n_;
    n_ = 0;
    return s;
  }

 private:
  const uint8_t* p_;
  size_t n_;
};

// A broken contract (not a rejected input) is a bug: report and abort so
// that libFuzzer saves the input and the replay test fails.
[[noreturn]] inline void Fail(const char* file, int line, const char* what) {
  std::fprintf(stderr, "%s:%d: fuzz invariant violated: %s\n", file, line,
               what);
  std::fflush(stderr);
  std::abort();
}

// Set by the replay (replay_main.cc) for a committed input whose file name
// ends in "_ok": one that must be accepted, so that a change which starts
// rejecting valid input fails the replay instead of passing as a rejection.
// libFuzzer never sets it.
inline bool& MustAccept() {
  static bool must = false;
  return must;
}

// Every harness calls this on each path where the code under test rejected
// the input (`what` names the stage).
inline void Rejected(const char* file, int line, const char* what) {
  if (MustAccept()) Fail(file, line, what);
}

}  // namespace mugshot::fuzz

#define FUZZ_REJECTED(what) \
  ::mugshot::fuzz::Rejected(__FILE__, __LINE__, "a must-accept input was rejected by " what)

#define FUZZ_CHECK(cond) \
  ((cond) ? (void)0 : ::mugshot::fuzz::Fail(__FILE__, __LINE__, #cond))
