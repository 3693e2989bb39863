// Portable random numbers: std::mt19937_64 is specified bit for bit by the
// standard, but std::uniform_real_distribution / normal_distribution are not
// (libstdc++, libc++ and MSVC differ), so the transforms are our own.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

namespace mugshot::sim::internal {

// splitmix64 finaliser: derives independent stream seeds from (seed, index).
inline uint64_t MixSeed(uint64_t seed, uint64_t index) {
  uint64_t z = seed + 0x9E3779B97F4A7C15ull * (index + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// Not thread-safe; one per thread/stream.
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}

  uint64_t Bits() { return engine_(); }
  // Uniform in [0, 1) with 53 random bits.
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [0, n) for n > 0 (multiply-shift; bias < 2^-32 for the
  // small n used here).
  uint64_t Index(uint64_t n) {
    return static_cast<uint64_t>(
        (static_cast<unsigned __int128>(engine_()) * n) >> 64);
  }
  bool Bernoulli(double p) { return Uniform() < p; }
  // Standard normal by Marsaglia's polar method (no trigonometry); both
  // values of a pair are used.
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double x, y, s;
    do {
      x = 2.0 * Uniform() - 1.0;
      y = 2.0 * Uniform() - 1.0;
      s = x * x + y * y;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = y * f;
    has_spare_ = true;
    return x * f;
  }
  double Normal(double mean, double sigma) { return mean + sigma * Normal(); }
  // Cheap approximate standard normal from one draw: the sum of four 16-bit
  // uniforms, centred and scaled to unit variance (Irwin-Hall; tails end at
  // +-3.46). No libm, so it is also bit-portable. For colour noise.
  float FastNormal() {
    const uint64_t b = engine_();
    const uint32_t sum = static_cast<uint32_t>(b & 0xFFFF) +
                         static_cast<uint32_t>((b >> 16) & 0xFFFF) +
                         static_cast<uint32_t>((b >> 32) & 0xFFFF) +
                         static_cast<uint32_t>(b >> 48);
    // Each term is uniform on {0..65535} + 0.5 after centring: mean 2^17 - 2.
    constexpr float kScale = 1.7320508f / 65536.0f;  // sqrt(12 / 4) / 2^16
    return (static_cast<float>(sum) + 2.0f - 131072.0f) * kScale;
  }
  // Two uniforms in [0, 1) with 32 bits each from one draw.
  void Uniform2(double* a, double* b) {
    const uint64_t x = engine_();
    *a = static_cast<double>(x >> 32) * 0x1.0p-32;
    *b = static_cast<double>(x & 0xFFFFFFFFu) * 0x1.0p-32;
  }

 private:
  std::mt19937_64 engine_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace mugshot::sim::internal
