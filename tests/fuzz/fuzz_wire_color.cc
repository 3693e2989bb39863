// Fuzzes wire::DecodeColor (JPEG via TurboJPEG, PNG via libpng, raw zstd),
// the server's first look at RgbdFrame.color.
//
// Input: [codec u8 % 4: 0 none, 1 JPEG, 2 PNG, 3 zstd] [width u16 % 641]
//        [height u16 % 481] [payload...]
//
// Contract checked on success: kNone gives an empty image; otherwise the
// image has the declared size, and the lossless codecs round-trip it.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "fuzz_util.h"
#include "mugshot/wire/codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace mugshot::wire;
  mugshot::fuzz::Input in(data, size);
  static constexpr ColorCodec kCodecs[] = {ColorCodec::kNone, ColorCodec::kJpeg,
                                           ColorCodec::kPng, ColorCodec::kZstd};
  const ColorCodec codec = kCodecs[in.U8() % 4];
  const uint32_t width = in.U16() % 641;
  const uint32_t height = in.U16() % 481;
  Limits limits;
  limits.max_width = 640;
  limits.max_height = 480;
  limits.max_pixels = 640 * 480;

  auto img = DecodeColor(in.Rest(), codec, width, height, limits);
  if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) {
    std::fprintf(stderr, "DecodeColor: %s\n",
                 img.ok() ? "ok" : img.status().ToString().c_str());
  }
  if (!img.ok()) {
    FUZZ_REJECTED("DecodeColor");
    FUZZ_CHECK(img.status().code() == mugshot::StatusCode::kInvalidArgument);
    return 0;
  }
  if (codec == ColorCodec::kNone) {
    FUZZ_CHECK(img->rgb.empty());
    return 0;
  }
  FUZZ_CHECK(img->width == width && img->height == height);
  FUZZ_CHECK(img->rgb.size() == size_t{width} * height * 3);
  if (codec == ColorCodec::kPng || codec == ColorCodec::kZstd) {
    auto bytes = EncodeColor(*img, codec);
    FUZZ_CHECK(bytes.ok());
    auto again = DecodeColor(*bytes, codec, width, height, limits);
    FUZZ_CHECK(again.ok());
    FUZZ_CHECK(again->rgb == img->rgb);
  }
  return 0;
}
