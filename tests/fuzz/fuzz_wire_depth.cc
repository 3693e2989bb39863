// Fuzzes wire::DecodeDepth, the server's first look at a client's depth
// bytes (RgbdFrame.depth).
//
// Input: [codec u8: bit 0, 0 = RVL, 1 = zstd] [width u16 % 641]
//        [height u16 % 481] [payload...]
// Dimensions stay <= 640x480 (the Kinect frame) so each run is fast; 0 is
// reachable on purpose (the zero-size path).
//
// Contract checked on success: the image has the declared size, and a
// lossless re-encode decodes to the same values with both codecs.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "fuzz_util.h"
#include "mugshot/wire/codec.h"

namespace {

void CheckRoundTrip(const mugshot::wire::DepthImage& img,
                    mugshot::wire::DepthCodec codec) {
  using namespace mugshot::wire;
  auto bytes = EncodeDepth(img, codec);
  FUZZ_CHECK(bytes.ok());
  auto again = DecodeDepth(*bytes, codec, img.width, img.height);
  FUZZ_CHECK(again.ok());
  FUZZ_CHECK(again->data == img.data);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace mugshot::wire;
  mugshot::fuzz::Input in(data, size);
  const DepthCodec codec =
      (in.U8() & 1) ? DepthCodec::kZstd : DepthCodec::kRvl;
  const uint32_t width = in.U16() % 641;
  const uint32_t height = in.U16() % 481;
  Limits limits;
  limits.max_width = 640;
  limits.max_height = 480;
  limits.max_pixels = 640 * 480;

  auto img = DecodeDepth(in.Rest(), codec, width, height, limits);
  if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) {
    std::fprintf(stderr, "DecodeDepth: %s\n",
                 img.ok() ? "ok" : img.status().ToString().c_str());
  }
  if (!img.ok()) {
    FUZZ_REJECTED("DecodeDepth");
    FUZZ_CHECK(img.status().code() == mugshot::StatusCode::kInvalidArgument);
    return 0;
  }
  FUZZ_CHECK(img->width == width && img->height == height);
  FUZZ_CHECK(img->data.size() == size_t{width} * height);
  CheckRoundTrip(*img, DepthCodec::kRvl);
  CheckRoundTrip(*img, DepthCodec::kZstd);
  return 0;
}
