// The compressed RGB-D wire format: codecs for organized depth/colour frames
// and for packed point clusters. Pure byte-level code with no PCL or protobuf
// types, so the client library can use it without the server's dependencies.
//
// Every decoder validates the declared sizes against Limits before it
// allocates, and returns kInvalidArgument (never crashes, never allocates
// more than the limits allow) on truncated data, trailing garbage,
// mismatched dimensions or a decompression bomb. Encoders return
// kInvalidArgument for inconsistent inputs. All functions are thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot::wire {

// Hard limits, checked before any allocation.
struct Limits {
  uint32_t max_width = 4096;
  uint32_t max_height = 4096;
  uint32_t max_pixels = 4096u * 3072u;
  uint32_t max_cluster_points = 5'000'000;
};
inline constexpr Limits kDefaultLimits{};

enum class DepthCodec { kRvl, kZstd };
enum class ColorCodec { kNone, kJpeg, kPng, kZstd };

// Row-major 16-bit depth counts; 0 = no return.
struct DepthImage {
  uint32_t width = 0;
  uint32_t height = 0;
  std::vector<uint16_t> data;  // width * height
};

// Row-major interleaved RGB8.
struct ColorImage {
  uint32_t width = 0;
  uint32_t height = 0;
  std::vector<uint8_t> rgb;  // 3 * width * height
};

struct Intrinsics {
  float fx = 525.0f, fy = 525.0f, cx = 319.5f, cy = 239.5f;
};

StatusOr<std::string> EncodeDepth(const DepthImage& depth, DepthCodec codec);
// width/height are the declared frame size; the payload must decode to
// exactly width * height values.
StatusOr<DepthImage> DecodeDepth(std::string_view bytes, DepthCodec codec,
                                 uint32_t width, uint32_t height,
                                 const Limits& limits = kDefaultLimits);

// jpeg_quality in [1, 100]; ignored by the lossless codecs. kNone encodes to
// an empty string.
StatusOr<std::string> EncodeColor(const ColorImage& color, ColorCodec codec,
                                  int jpeg_quality = 90);
StatusOr<ColorImage> DecodeColor(std::string_view bytes, ColorCodec codec,
                                 uint32_t width, uint32_t height,
                                 const Limits& limits = kDefaultLimits);

// Unorganized points: xyz in metres (3 per point), rgb (3 per point).
struct Points {
  std::vector<float> xyz;
  std::vector<uint8_t> rgb;
  std::size_t size() const { return xyz.size() / 3; }
};

// Quantises to quantum_m (> 0, default 1 mm) and zstd-compresses positions
// and colours. Non-finite points and points beyond +-(2^31 quantum) are
// rejected with kInvalidArgument (callers drop NaNs first). Encoding is
// canonical: the same points give the same bytes (usable as a content hash).
StatusOr<std::string> EncodeCluster(const Points& points,
                                    float quantum_m = 0.001f);
StatusOr<Points> DecodeCluster(std::string_view bytes, uint32_t point_count,
                               float quantum_m,
                               const Limits& limits = kDefaultLimits);

// Depth image from an organized cloud (xyz per pixel, NaN = no return):
// depth = round(z / depth_unit_m). Used to send PCD frames as RGB-D.
// Also estimates intrinsics from the points by least squares (u = fx x/z + cx)
// and returns kInvalidArgument if fewer than 100 finite points or the fit is
// inconsistent (the cloud was not a pinhole projection).
struct OrganizedFrame {
  DepthImage depth;
  ColorImage color;
  Intrinsics intrinsics;
};
StatusOr<OrganizedFrame> FrameFromOrganizedPoints(const float* xyz,
                                                  const uint8_t* rgb,
                                                  uint32_t width,
                                                  uint32_t height,
                                                  float depth_unit_m);

// Inverse: back-projects the depth image to xyz (NaN where depth is 0).
// color may be empty (points become grey 128).
StatusOr<Points> PointsFromFrame(const DepthImage& depth,
                                 const ColorImage& color,
                                 const Intrinsics& intrinsics,
                                 float depth_unit_m);

// Where PointsFromFrameInto writes pixel i (row-major): x, y, z as three
// consecutive floats at xyz + i * xyz_stride bytes, and the red, green and
// blue bytes at rgb[0], rgb[1], rgb[2] + i * rgb_stride, so a caller's own
// point type (e.g. PCL's, colour stored as BGRA) is filled in place without
// an intermediate copy. The caller owns the memory: width * height points.
struct PointSink {
  unsigned char* xyz = nullptr;
  std::size_t xyz_stride = 0;
  unsigned char* rgb[3] = {nullptr, nullptr, nullptr};
  std::size_t rgb_stride = 0;
};
// PointsFromFrame into `out`; returns the number of finite points, or
// kInvalidArgument as PointsFromFrame does (nothing written then).
StatusOr<std::size_t> PointsFromFrameInto(const DepthImage& depth,
                                          const ColorImage& color,
                                          const Intrinsics& intrinsics,
                                          float depth_unit_m,
                                          const PointSink& out);
// The same for rows [row_begin, row_end) only (clamped to the frame; the
// other rows are not written), so that two threads can each fill part of
// one frame. Same checks and errors; returns that part's finite points.
StatusOr<std::size_t> PointsFromFrameRowsInto(
    const DepthImage& depth, const ColorImage& color,
    const Intrinsics& intrinsics, float depth_unit_m, const PointSink& out,
    uint32_t row_begin, uint32_t row_end);

// Lower-case hex SHA-256 of a byte string (OpenSSL), for content hashes.
std::string ContentHash(std::string_view bytes);

}  // namespace mugshot::wire
