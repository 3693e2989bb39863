// Implementation of the mugshot wire format (see codec.h).
//
// Byte layouts (all integers little-endian):
//
// kRvl depth payload:
//   0   4  magic "MRVL"
//   4   1  version (1)
//   5   1  flags: bit 0 = the RVL word stream below is wrapped in one zstd
//          frame (the encoder sets it when that is smaller; see kRvlTryZstd);
//          other bits must be 0
//   6   2  reserved, 0
//   8   4  width
//   12  4  height
//   16  -  RVL stream: uint32 words, nibbles consumed from the most
//          significant end (Wilson 2017, as ROS
//          compressed_depth_image_transport rvl_codec.cpp, but with the word
//          byte order fixed to little-endian). The stream is a sequence of
//          (zeros, nonzeros, nonzeros x zigzag(delta)) runs of 3-bit-per-nibble
//          variable-length integers; the last word is zero-padded. Nothing may
//          follow the last word.
//
// kZstd depth payload: exactly one zstd frame of width*height uint16 values
//   (row-major, little-endian), content size recorded in the frame header.
// kZstd colour payload: exactly one zstd frame of width*height*3 RGB8 bytes.
// kJpeg colour payload: a baseline JFIF stream (TurboJPEG, 4:2:0), ending at
// EOI. kPng colour payload: an 8-bit RGB, non-interlaced PNG. kNone colour
// payload: empty.
//
// Packed cluster:
//   0   4  magic "MCLU"
//   4   1  version (1)
//   5   1  flags: bit 0 = colours present; other bits must be 0
//   6   2  reserved, 0
//   8   4  point count
//   12  4  quantum_m as IEEE-754 float bits (must equal the caller's)
//   16  -  one zstd frame whose content is, for each axis x, y, z in turn,
//          point_count varints (LEB128) of zigzag(q[i] - q[i-1]) computed
//          modulo 2^32 with q[-1] = 0, q = round(coordinate / quantum); then,
//          if colours are present, the R, G and B planes, each delta-coded
//          modulo 256 in input order.
#include "mugshot/wire/codec.h"

#include <openssl/evp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "codec_internal.h"

namespace mugshot::wire {
namespace {

using internal::Bytes;
using internal::CheckDims;
using internal::CheckEncodeDims;
using internal::GetU32;
using internal::JpegDecode;
using internal::JpegEncode;
using internal::PngDecode;
using internal::PngEncode;
using internal::PutU32;
using internal::RvlDecode;
using internal::RvlEncode;
using internal::Str;
using internal::ZstdCompress;
using internal::ZstdDecompressExact;
using internal::ZstdFrameContentSize;

constexpr char kRvlMagic[4] = {'M', 'R', 'V', 'L'};
constexpr char kClusterMagic[4] = {'M', 'C', 'L', 'U'};
constexpr uint8_t kFormatVersion = 1;
constexpr size_t kHeaderSize = 16;
constexpr uint8_t kRvlFlagZstd = 0x01;
constexpr uint8_t kClusterFlagColor = 0x01;
// RVL's nibble stream is far from entropy-coded: on the Kinect VGA frames
// zstd-1 shrinks it from ~147 KB to ~60 KB (RVL alone is 4.2:1, RVL+zstd
// 10:1, zstd alone on raw depth 7.7:1) for about a millisecond.
constexpr bool kRvlTryZstd = true;
constexpr int kRvlZstdLevel = 1;
constexpr int kZstdLevel = 3;

// --- cluster helpers
// ----------------------------------------------------------

void PutVarint(std::string& out, uint32_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<char>(v));
}

// Canonical LEB128 only (no overlong forms), so decode(encode) is a bijection.
bool GetVarint(const unsigned char*& p, const unsigned char* end, uint32_t* v) {
  uint32_t result = 0;
  for (int i = 0; i < 5; ++i) {
    if (p == end) return false;
    const uint32_t b = *p++;
    if (i == 4 && b > 0x0f) return false;
    result |= (b & 0x7f) << (7 * i);
    if (!(b & 0x80)) {
      if (i > 0 && b == 0) return false;
      *v = result;
      return true;
    }
  }
  return false;
}

uint32_t ZigZag(uint32_t d) {
  return (d << 1) ^ static_cast<uint32_t>(static_cast<int32_t>(d) >> 31);
}
uint32_t UnZigZag(uint32_t z) { return (z >> 1) ^ (0u - (z & 1)); }

}  // namespace

// --- depth
// --------------------------------------------------------------------

StatusOr<std::string> EncodeDepth(const DepthImage& depth, DepthCodec codec) {
  MUGSHOT_RETURN_IF_ERROR(CheckEncodeDims("encode depth", depth.width,
                                          depth.height, depth.data.size(), 1));
  const size_t n = depth.data.size();
  switch (codec) {
    case DepthCodec::kRvl: {
      std::string rvl = RvlEncode(depth.data.data(), n);
      uint8_t flags = 0;
      if (kRvlTryZstd) {
        MUGSHOT_ASSIGN_OR_RETURN(
            std::string z, ZstdCompress(rvl.data(), rvl.size(), kRvlZstdLevel));
        if (z.size() < rvl.size()) {
          rvl = std::move(z);
          flags |= kRvlFlagZstd;
        }
      }
      std::string out(kRvlMagic, 4);
      out.push_back(static_cast<char>(kFormatVersion));
      out.push_back(static_cast<char>(flags));
      out.append(2, '\0');
      PutU32(out, depth.width);
      PutU32(out, depth.height);
      out += rvl;
      return out;
    }
    case DepthCodec::kZstd: {
      std::string le(n * 2, '\0');
      for (size_t i = 0; i < n; ++i) {
        le[2 * i] = static_cast<char>(depth.data[i] & 0xff);
        le[2 * i + 1] = static_cast<char>(depth.data[i] >> 8);
      }
      return ZstdCompress(le.data(), le.size(), kZstdLevel);
    }
  }
  return InvalidArgumentError("encode depth: unknown codec " +
                              Str(static_cast<int>(codec)));
}

StatusOr<DepthImage> DecodeDepth(std::string_view bytes, DepthCodec codec,
                                 uint32_t width, uint32_t height,
                                 const Limits& limits) {
  MUGSHOT_RETURN_IF_ERROR(CheckDims("decode depth", width, height, limits));
  const size_t n = size_t{width} * height;
  DepthImage img;
  img.width = width;
  img.height = height;
  switch (codec) {
    case DepthCodec::kRvl: {
      if (bytes.size() < kHeaderSize) {
        return InvalidArgumentError(
            "rvl depth: payload truncated: " + Str(bytes.size()) +
            " bytes, header needs " + Str(kHeaderSize));
      }
      const unsigned char* p = Bytes(bytes);
      if (std::memcmp(p, kRvlMagic, 4) != 0) {
        return InvalidArgumentError("rvl depth: bad magic");
      }
      if (p[4] != kFormatVersion) {
        return InvalidArgumentError("rvl depth: unsupported version " +
                                    Str(p[4]));
      }
      const uint8_t flags = p[5];
      if ((flags & ~kRvlFlagZstd) != 0 || p[6] != 0 || p[7] != 0) {
        return InvalidArgumentError("rvl depth: unknown flags " + Str(flags));
      }
      const uint32_t w = GetU32(p + 8), h = GetU32(p + 12);
      if (w != width || h != height) {
        return InvalidArgumentError("rvl depth: payload is " + Str(w) + "x" +
                                    Str(h) + ", declared " + Str(width) + "x" +
                                    Str(height));
      }
      std::string_view body = bytes.substr(kHeaderSize);
      std::string unwrapped;
      if (flags & kRvlFlagZstd) {
        // The encoder never emits more than ~7 bytes per value (a 6-nibble
        // delta plus run lengths for at most n/2 + 1 runs); refuse frames
        // that declare more before allocating.
        MUGSHOT_ASSIGN_OR_RETURN(uint64_t content,
                                 ZstdFrameContentSize("rvl depth", body));
        const uint64_t bound = uint64_t{n} * 8 + 64;
        if (content > bound || content % 4 != 0) {
          return InvalidArgumentError("rvl depth: zstd frame declares " +
                                      Str(content) + " bytes, impossible for " +
                                      Str(n) + " values");
        }
        unwrapped.resize(content);
        MUGSHOT_RETURN_IF_ERROR(
            ZstdDecompressExact("rvl depth", body, unwrapped.data(), content));
        body = unwrapped;
      }
      img.data.resize(n);
      MUGSHOT_RETURN_IF_ERROR(
          RvlDecode(Bytes(body), body.size(), img.data.data(), n));
      return img;
    }
    case DepthCodec::kZstd: {
      MUGSHOT_ASSIGN_OR_RETURN(uint64_t content,
                               ZstdFrameContentSize("zstd depth", bytes));
      if (content != uint64_t{n} * 2) {
        return InvalidArgumentError("zstd depth: frame declares " +
                                    Str(content) + " bytes, expected " +
                                    Str(uint64_t{n} * 2) + " (" + Str(width) +
                                    "x" + Str(height) + " uint16)");
      }
      img.data.resize(n);
      MUGSHOT_RETURN_IF_ERROR(
          ZstdDecompressExact("zstd depth", bytes, img.data.data(), n * 2));
      // The payload is little-endian; swap in place on big-endian hosts.
      const uint16_t probe = 1;
      if (*reinterpret_cast<const uint8_t*>(&probe) != 1) {
        for (auto& v : img.data) v = static_cast<uint16_t>((v >> 8) | (v << 8));
      }
      return img;
    }
  }
  return InvalidArgumentError("decode depth: unknown codec " +
                              Str(static_cast<int>(codec)));
}

// --- colour
// -------------------------------------------------------------------

StatusOr<std::string> EncodeColor(const ColorImage& color, ColorCodec codec,
                                  int jpeg_quality) {
  if (codec == ColorCodec::kNone) return std::string();
  MUGSHOT_RETURN_IF_ERROR(CheckEncodeDims("encode colour", color.width,
                                          color.height, color.rgb.size(), 3));
  switch (codec) {
    case ColorCodec::kNone:
      return std::string();
    case ColorCodec::kJpeg:
      return JpegEncode(color, jpeg_quality);
    case ColorCodec::kPng:
      return PngEncode(color);
    case ColorCodec::kZstd:
      return ZstdCompress(color.rgb.data(), color.rgb.size(), kZstdLevel);
  }
  return InvalidArgumentError("encode colour: unknown codec " +
                              Str(static_cast<int>(codec)));
}

StatusOr<ColorImage> DecodeColor(std::string_view bytes, ColorCodec codec,
                                 uint32_t width, uint32_t height,
                                 const Limits& limits) {
  if (codec == ColorCodec::kNone) {
    if (!bytes.empty()) {
      return InvalidArgumentError(
          "colour codec none: expected an empty payload, got " +
          Str(bytes.size()) + " bytes");
    }
    return ColorImage{};
  }
  MUGSHOT_RETURN_IF_ERROR(CheckDims("decode colour", width, height, limits));
  switch (codec) {
    case ColorCodec::kNone:
      break;
    case ColorCodec::kJpeg:
      return JpegDecode(bytes, width, height);
    case ColorCodec::kPng:
      return PngDecode(bytes, width, height);
    case ColorCodec::kZstd: {
      const uint64_t expected = uint64_t{width} * height * 3;
      MUGSHOT_ASSIGN_OR_RETURN(uint64_t content,
                               ZstdFrameContentSize("zstd colour", bytes));
      if (content != expected) {
        return InvalidArgumentError("zstd colour: frame declares " +
                                    Str(content) + " bytes, expected " +
                                    Str(expected) + " (" + Str(width) + "x" +
                                    Str(height) + " RGB8)");
      }
      ColorImage img;
      img.width = width;
      img.height = height;
      img.rgb.resize(expected);
      MUGSHOT_RETURN_IF_ERROR(
          ZstdDecompressExact("zstd colour", bytes, img.rgb.data(), expected));
      return img;
    }
  }
  return InvalidArgumentError("decode colour: unknown codec " +
                              Str(static_cast<int>(codec)));
}

// --- cluster
// ------------------------------------------------------------------

StatusOr<std::string> EncodeCluster(const Points& points, float quantum_m) {
  if (!(quantum_m > 0.0f) || !std::isfinite(quantum_m)) {
    return InvalidArgumentError(
        "encode cluster: quantum must be finite and > 0, got " +
        std::to_string(quantum_m));
  }
  if (points.xyz.size() % 3 != 0) {
    return InvalidArgumentError("encode cluster: xyz has " +
                                Str(points.xyz.size()) +
                                " floats, not a multiple of 3");
  }
  const size_t n = points.size();
  if (n > std::numeric_limits<uint32_t>::max()) {
    return InvalidArgumentError("encode cluster: too many points");
  }
  const bool has_color = !points.rgb.empty();
  if (has_color && points.rgb.size() != points.xyz.size()) {
    return InvalidArgumentError("encode cluster: rgb has " +
                                Str(points.rgb.size()) + " bytes for " +
                                Str(n) + " points (need 0 or 3 per point)");
  }
  std::vector<int32_t> q(points.xyz.size());
  const double limit = 2147483647.0;
  for (size_t i = 0; i < points.xyz.size(); ++i) {
    const float v = points.xyz[i];
    if (!std::isfinite(v)) {
      return InvalidArgumentError("encode cluster: point " + Str(i / 3) +
                                  " is not finite (drop NaNs first)");
    }
    const double s = std::nearbyint(static_cast<double>(v) / quantum_m);
    if (s > limit || s < -limit) {
      return InvalidArgumentError("encode cluster: point " + Str(i / 3) +
                                  " is beyond +-2^31 quanta");
    }
    q[i] = static_cast<int32_t>(s);
  }
  std::string body;
  body.reserve(n * (has_color ? 9 : 6));
  for (int axis = 0; axis < 3; ++axis) {
    uint32_t prev = 0;
    for (size_t i = 0; i < n; ++i) {
      const uint32_t cur = static_cast<uint32_t>(q[3 * i + axis]);
      PutVarint(body, ZigZag(cur - prev));
      prev = cur;
    }
  }
  if (has_color) {
    for (int ch = 0; ch < 3; ++ch) {
      uint8_t prev = 0;
      for (size_t i = 0; i < n; ++i) {
        const uint8_t cur = points.rgb[3 * i + ch];
        body.push_back(static_cast<char>(static_cast<uint8_t>(cur - prev)));
        prev = cur;
      }
    }
  }
  MUGSHOT_ASSIGN_OR_RETURN(std::string z,
                           ZstdCompress(body.data(), body.size(), kZstdLevel));
  std::string out(kClusterMagic, 4);
  out.push_back(static_cast<char>(kFormatVersion));
  out.push_back(static_cast<char>(has_color ? kClusterFlagColor : 0));
  out.append(2, '\0');
  PutU32(out, static_cast<uint32_t>(n));
  uint32_t qbits;
  std::memcpy(&qbits, &quantum_m, 4);
  PutU32(out, qbits);
  out += z;
  return out;
}

StatusOr<Points> DecodeCluster(std::string_view bytes, uint32_t point_count,
                               float quantum_m, const Limits& limits) {
  if (!(quantum_m > 0.0f) || !std::isfinite(quantum_m)) {
    return InvalidArgumentError(
        "decode cluster: quantum must be finite and > 0");
  }
  if (point_count > limits.max_cluster_points) {
    return InvalidArgumentError("decode cluster: " + Str(point_count) +
                                " points exceed the limit of " +
                                Str(limits.max_cluster_points));
  }
  if (bytes.size() < kHeaderSize) {
    return InvalidArgumentError(
        "decode cluster: payload truncated: " + Str(bytes.size()) +
        " bytes, header needs " + Str(kHeaderSize));
  }
  const unsigned char* h = Bytes(bytes);
  if (std::memcmp(h, kClusterMagic, 4) != 0) {
    return InvalidArgumentError("decode cluster: bad magic");
  }
  if (h[4] != kFormatVersion) {
    return InvalidArgumentError("decode cluster: unsupported version " +
                                Str(h[4]));
  }
  const uint8_t flags = h[5];
  if ((flags & ~kClusterFlagColor) != 0 || h[6] != 0 || h[7] != 0) {
    return InvalidArgumentError("decode cluster: unknown flags " + Str(flags));
  }
  const uint32_t n = GetU32(h + 8);
  if (n != point_count) {
    return InvalidArgumentError("decode cluster: payload holds " + Str(n) +
                                " points, declared " + Str(point_count));
  }
  uint32_t qbits_expected, qbits = GetU32(h + 12);
  std::memcpy(&qbits_expected, &quantum_m, 4);
  if (qbits != qbits_expected) {
    float q;
    std::memcpy(&q, &qbits, 4);
    return InvalidArgumentError("decode cluster: payload quantum " +
                                std::to_string(q) + " m, declared " +
                                std::to_string(quantum_m) + " m");
  }
  const bool has_color = flags & kClusterFlagColor;
  std::string_view frame = bytes.substr(kHeaderSize);
  MUGSHOT_ASSIGN_OR_RETURN(uint64_t content,
                           ZstdFrameContentSize("decode cluster", frame));
  const uint64_t min_size = uint64_t{n} * (has_color ? 6 : 3);
  const uint64_t max_size = uint64_t{n} * (has_color ? 18 : 15);
  if (content < min_size || content > max_size) {
    return InvalidArgumentError("decode cluster: zstd frame declares " +
                                Str(content) + " bytes, impossible for " +
                                Str(n) + " points");
  }
  std::string body(content, '\0');
  MUGSHOT_RETURN_IF_ERROR(
      ZstdDecompressExact("decode cluster", frame, body.data(), content));

  Points pts;
  pts.xyz.resize(size_t{n} * 3);
  const unsigned char* p = Bytes(body);
  const unsigned char* end = p + body.size();
  for (int axis = 0; axis < 3; ++axis) {
    uint32_t prev = 0;
    for (uint32_t i = 0; i < n; ++i) {
      uint32_t zz;
      if (!GetVarint(p, end, &zz)) {
        return InvalidArgumentError(
            "decode cluster: payload truncated or corrupt at "
            "coordinate " +
            Str(axis) + " of point " + Str(i));
      }
      prev += UnZigZag(zz);
      pts.xyz[size_t{i} * 3 + axis] = static_cast<float>(
          static_cast<double>(static_cast<int32_t>(prev)) * quantum_m);
    }
  }
  if (has_color) {
    if (static_cast<uint64_t>(end - p) != uint64_t{n} * 3) {
      return InvalidArgumentError("decode cluster: colour planes hold " +
                                  Str(end - p) + " bytes, expected " +
                                  Str(uint64_t{n} * 3));
    }
    pts.rgb.resize(size_t{n} * 3);
    for (int ch = 0; ch < 3; ++ch) {
      uint8_t prev = 0;
      for (uint32_t i = 0; i < n; ++i) {
        prev = static_cast<uint8_t>(prev + *p++);
        pts.rgb[size_t{i} * 3 + ch] = prev;
      }
    }
  }
  if (p != end) {
    return InvalidArgumentError("decode cluster: " + Str(end - p) +
                                " trailing bytes after " + Str(n) + " points");
  }
  return pts;
}

// --- organized frames
// -----------------------------------------------------------

StatusOr<OrganizedFrame> FrameFromOrganizedPoints(const float* xyz,
                                                  const uint8_t* rgb,
                                                  uint32_t width,
                                                  uint32_t height,
                                                  float depth_unit_m) {
  if (!xyz) return InvalidArgumentError("organized frame: xyz is null");
  if (!(depth_unit_m > 0.0f) || !std::isfinite(depth_unit_m)) {
    return InvalidArgumentError(
        "organized frame: depth unit must be finite and > 0");
  }
  MUGSHOT_RETURN_IF_ERROR(
      CheckDims("organized frame", width, height, kDefaultLimits));
  const size_t n = size_t{width} * height;
  OrganizedFrame frame;
  frame.depth.width = width;
  frame.depth.height = height;
  frame.depth.data.assign(n, 0);

  // Accumulate for the two independent 1-D regressions u ~ a and v ~ b
  // (a = x/z, b = y/z). Two passes around the means keep double precision
  // comfortable for 300k points.
  size_t count = 0;
  double sum_a = 0, sum_u = 0, sum_b = 0, sum_v = 0;
  for (uint32_t v = 0; v < height; ++v) {
    for (uint32_t u = 0; u < width; ++u) {
      const size_t i = size_t{v} * width + u;
      const float x = xyz[3 * i], y = xyz[3 * i + 1], z = xyz[3 * i + 2];
      if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
      if (z <= 0.0f) {
        return InvalidArgumentError("organized frame: pixel (" + Str(u) + ", " +
                                    Str(v) +
                                    ") has z <= 0 (not a camera frame)");
      }
      const double d = std::nearbyint(static_cast<double>(z) / depth_unit_m);
      if (d < 1 || d > 65535) {
        return InvalidArgumentError("organized frame: pixel (" + Str(u) + ", " +
                                    Str(v) + ") z=" + std::to_string(z) +
                                    " m does not fit 16 bits at unit " +
                                    std::to_string(depth_unit_m) + " m");
      }
      frame.depth.data[i] = static_cast<uint16_t>(d);
      ++count;
      sum_a += double{x} / z;
      sum_b += double{y} / z;
      sum_u += u;
      sum_v += v;
    }
  }
  if (count < 100) {
    return InvalidArgumentError(
        "organized frame: only " + Str(count) +
        " finite points, need >= 100 to estimate intrinsics");
  }
  const double ma = sum_a / count, mb = sum_b / count, mu = sum_u / count,
               mv = sum_v / count;
  double saa = 0, sau = 0, sbb = 0, sbv = 0;
  for (uint32_t v = 0; v < height; ++v) {
    for (uint32_t u = 0; u < width; ++u) {
      const size_t i = size_t{v} * width + u;
      if (frame.depth.data[i] == 0) continue;
      const double a = double{xyz[3 * i]} / xyz[3 * i + 2] - ma;
      const double b = double{xyz[3 * i + 1]} / xyz[3 * i + 2] - mb;
      saa += a * a;
      sau += a * (u - mu);
      sbb += b * b;
      sbv += b * (v - mv);
    }
  }
  if (!(saa > 0) || !(sbb > 0)) {
    return InvalidArgumentError(
        "organized frame: points span no angle in x or y; cannot estimate "
        "intrinsics");
  }
  const double fx = sau / saa, cx = mu - fx * ma;
  const double fy = sbv / sbb, cy = mv - fy * mb;
  double sq = 0, worst = 0;
  for (uint32_t v = 0; v < height; ++v) {
    for (uint32_t u = 0; u < width; ++u) {
      const size_t i = size_t{v} * width + u;
      if (frame.depth.data[i] == 0) continue;
      const double z = xyz[3 * i + 2];
      const double ru = fx * (xyz[3 * i] / z) + cx - u;
      const double rv = fy * (xyz[3 * i + 1] / z) + cy - v;
      sq += ru * ru + rv * rv;
      worst = std::max({worst, std::abs(ru), std::abs(rv)});
    }
  }
  const double rms = std::sqrt(sq / (2.0 * count));
  // A pinhole cloud re-projects to its own pixel to float precision; half a
  // pixel RMS means the cloud was not organized by projection (or was
  // filtered/resampled), and its intrinsics would misplace points.
  if (!(fx > 0) || !(fy > 0) || !(rms < 0.5) || !(worst < 2.0)) {
    return InvalidArgumentError(
        "organized frame: not a pinhole projection (fit fx=" +
        std::to_string(fx) + " fy=" + std::to_string(fy) + ", residual rms " +
        std::to_string(rms) + " px, max " + std::to_string(worst) + " px)");
  }
  frame.intrinsics.fx = static_cast<float>(fx);
  frame.intrinsics.fy = static_cast<float>(fy);
  frame.intrinsics.cx = static_cast<float>(cx);
  frame.intrinsics.cy = static_cast<float>(cy);
  if (rgb) {
    frame.color.width = width;
    frame.color.height = height;
    frame.color.rgb.assign(rgb, rgb + n * 3);
  }
  return frame;
}

StatusOr<std::size_t> PointsFromFrameInto(const DepthImage& depth,
                                          const ColorImage& color,
                                          const Intrinsics& intrinsics,
                                          float depth_unit_m,
                                          const PointSink& out) {
  return PointsFromFrameRowsInto(depth, color, intrinsics, depth_unit_m, out, 0,
                                 depth.height);
}

StatusOr<std::size_t> PointsFromFrameRowsInto(
    const DepthImage& depth, const ColorImage& color,
    const Intrinsics& intrinsics, float depth_unit_m, const PointSink& out,
    uint32_t row_begin, uint32_t row_end) {
  MUGSHOT_RETURN_IF_ERROR(CheckEncodeDims("points from frame: depth",
                                          depth.width, depth.height,
                                          depth.data.size(), 1));
  const bool has_color = !color.rgb.empty();
  if (has_color) {
    if (color.width != depth.width || color.height != depth.height ||
        color.rgb.size() != depth.data.size() * 3) {
      return InvalidArgumentError("points from frame: colour " +
                                  Str(color.width) + "x" + Str(color.height) +
                                  " (" + Str(color.rgb.size()) +
                                  " bytes) does not match depth " +
                                  Str(depth.width) + "x" + Str(depth.height));
    }
  }
  const Intrinsics& k = intrinsics;
  if (!(k.fx > 0) || !(k.fy > 0) || !std::isfinite(k.fx) ||
      !std::isfinite(k.fy) || !std::isfinite(k.cx) || !std::isfinite(k.cy)) {
    return InvalidArgumentError(
        "points from frame: intrinsics must be finite with fx, fy > 0");
  }
  if (!(depth_unit_m > 0.0f) || !std::isfinite(depth_unit_m)) {
    return InvalidArgumentError(
        "points from frame: depth unit must be finite and > 0");
  }
  if (out.xyz == nullptr || out.rgb[0] == nullptr || out.rgb[1] == nullptr ||
      out.rgb[2] == nullptr) {
    return InvalidArgumentError("points from frame: no destination");
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::size_t finite = 0;
  row_end = std::min(row_end, depth.height);
  for (uint32_t v = row_begin; v < row_end; ++v) {
    for (uint32_t u = 0; u < depth.width; ++u) {
      const size_t i = size_t{v} * depth.width + u;
      float p[3];
      if (depth.data[i] == 0) {
        p[0] = p[1] = p[2] = nan;
      } else {
        const float z = depth.data[i] * depth_unit_m;
        p[0] = (static_cast<float>(u) - k.cx) * z / k.fx;
        p[1] = (static_cast<float>(v) - k.cy) * z / k.fy;
        p[2] = z;
        ++finite;
      }
      std::memcpy(out.xyz + i * out.xyz_stride, p, sizeof(p));
      for (int c = 0; c < 3; ++c) {
        out.rgb[c][i * out.rgb_stride] = has_color ? color.rgb[3 * i + c] : 128;
      }
    }
  }
  return finite;
}

StatusOr<Points> PointsFromFrame(const DepthImage& depth,
                                 const ColorImage& color,
                                 const Intrinsics& intrinsics,
                                 float depth_unit_m) {
  Points pts;
  pts.xyz.resize(depth.data.size() * 3);
  pts.rgb.resize(depth.data.size() * 3);
  PointSink sink;
  sink.xyz = reinterpret_cast<unsigned char*>(pts.xyz.data());
  sink.xyz_stride = 3 * sizeof(float);
  for (int c = 0; c < 3; ++c) sink.rgb[c] = pts.rgb.data() + c;
  sink.rgb_stride = 3;
  MUGSHOT_RETURN_IF_ERROR(
      PointsFromFrameInto(depth, color, intrinsics, depth_unit_m, sink)
          .status());
  return pts;
}

std::string ContentHash(std::string_view bytes) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), md, &len, EVP_sha256(), nullptr) !=
      1) {
    return std::string();  // only on OpenSSL allocation failure
  }
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(len * 2);
  for (unsigned int i = 0; i < len; ++i) {
    out.push_back(kHex[md[i] >> 4]);
    out.push_back(kHex[md[i] & 0xf]);
  }
  return out;
}

}  // namespace mugshot::wire
