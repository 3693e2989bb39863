// The pieces of the wire format that codec.cc (the payload layouts, see
// its file comment) and image_codecs.cc (the zstd, RVL, JPEG and PNG
// streams inside the payloads) share: byte helpers, the size checks, and
// the stream codecs. Private to mugshot_wire.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "mugshot/core/status.h"
#include "mugshot/wire/codec.h"

namespace mugshot::wire::internal {

inline std::string Str(uint64_t v) { return std::to_string(v); }

inline void PutU32(std::string& out, uint32_t v) {
  for (int i = 0; i < 4; ++i)
    out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

inline uint32_t GetU32(const unsigned char* p) {
  return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16) |
         (uint32_t{p[3]} << 24);
}

inline const unsigned char* Bytes(std::string_view s) {
  return reinterpret_cast<const unsigned char*>(s.data());
}

// Checks declared frame dims against the limits; the product is computed in
// 64 bits so that no later size computation can overflow.
inline Status CheckDims(const char* what, uint32_t width, uint32_t height,
                        const Limits& limits) {
  if (width == 0 || height == 0) {
    return InvalidArgumentError(std::string(what) + ": zero dimensions " +
                                Str(width) + "x" + Str(height));
  }
  if (width > limits.max_width || height > limits.max_height ||
      uint64_t{width} * height > limits.max_pixels) {
    return InvalidArgumentError(
        std::string(what) + ": dimensions " + Str(width) + "x" + Str(height) +
        " exceed the limits (" + Str(limits.max_width) + "x" +
        Str(limits.max_height) + ", " + Str(limits.max_pixels) + " pixels)");
  }
  return OkStatus();
}

// Encoders only check self-consistency; the bound on int keeps the C
// libraries' int-typed sizes valid.
inline Status CheckEncodeDims(const char* what, uint32_t width, uint32_t height,
                              size_t have, size_t per_pixel) {
  if (width == 0 || height == 0) {
    return InvalidArgumentError(std::string(what) + ": zero dimensions " +
                                Str(width) + "x" + Str(height));
  }
  const uint64_t pixels = uint64_t{width} * height;
  if (width > 65535 || height > 65535 || pixels > (1u << 30)) {
    return InvalidArgumentError(std::string(what) + ": dimensions " +
                                Str(width) + "x" + Str(height) + " too large");
  }
  if (have != pixels * per_pixel) {
    return InvalidArgumentError(
        std::string(what) + ": " + Str(width) + "x" + Str(height) + " needs " +
        Str(pixels * per_pixel) + " values, got " + Str(have));
  }
  return OkStatus();
}

// One zstd frame of `size` bytes at `level`.
StatusOr<std::string> ZstdCompress(const void* data, size_t size, int level);
// The content size a single zstd frame declares in its header;
// INVALID_ARGUMENT when `bytes` is not one frame that declares it.
StatusOr<uint64_t> ZstdFrameContentSize(const char* what,
                                        std::string_view bytes);
// Decompresses one zstd frame of exactly `expected` bytes into dst.
Status ZstdDecompressExact(const char* what, std::string_view bytes, void* dst,
                           size_t expected);
// The RVL word stream of n depth values, and its inverse into exactly n.
std::string RvlEncode(const uint16_t* in, size_t n);
Status RvlDecode(const unsigned char* data, size_t size, uint16_t* out,
                 size_t n);
// Baseline JFIF (TurboJPEG, 4:2:0) and 8-bit RGB PNG, each with the exact
// width x height its decoder must find.
StatusOr<std::string> JpegEncode(const ColorImage& c, int quality);
StatusOr<ColorImage> JpegDecode(std::string_view bytes, uint32_t width,
                                uint32_t height);
StatusOr<std::string> PngEncode(const ColorImage& c);
StatusOr<ColorImage> PngDecode(std::string_view bytes, uint32_t width,
                               uint32_t height);

}  // namespace mugshot::wire::internal
