// Test-only loader for the Kinect RGB + 16-bit depth TIFF pairs in
// pcl-scenes/grabber_sequences/tiff (libtiff; the codec never sees TIFF).
#pragma once

#include <gtest/gtest.h>
#include <tiffio.h>

#include <cstring>
#include <string>
#include <vector>

#include "mugshot/wire/codec.h"
#include "test_data.h"

namespace mugshot::wire {

inline constexpr const char* kTiffDir = "pcl-scenes/grabber_sequences/tiff";
inline constexpr const char* kFrames[] = {"frame_20121214T142255.814212",
                                          "frame_20121214T142256.068683",
                                          "frame_20121214T142256.332395"};

inline bool LoadTiff(const std::string& path, uint16_t want_bits,
                     uint16_t want_spp, uint32_t* w, uint32_t* h,
                     std::vector<uint8_t>* bytes) {
  TIFF* tif = TIFFOpen(path.c_str(), "r");
  if (!tif) return false;
  uint16_t bits = 0, spp = 1, planar = PLANARCONFIG_CONTIG;
  TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, w);
  TIFFGetField(tif, TIFFTAG_IMAGELENGTH, h);
  TIFFGetField(tif, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLESPERPIXEL, &spp);
  TIFFGetFieldDefaulted(tif, TIFFTAG_PLANARCONFIG, &planar);
  bool ok =
      bits == want_bits && spp >= want_spp && planar == PLANARCONFIG_CONTIG;
  if (ok) {
    const tmsize_t line = TIFFScanlineSize(tif);
    std::vector<uint8_t> row(line);
    const size_t out_line = size_t{*w} * want_spp * (bits / 8);
    bytes->assign(out_line * *h, 0);
    for (uint32_t y = 0; y < *h && ok; ++y) {
      ok = TIFFReadScanline(tif, row.data(), y) >= 0;
      // Keep only the first want_spp samples (drops an alpha channel).
      const size_t px = size_t{spp} * (bits / 8),
                   keep = size_t{want_spp} * (bits / 8);
      for (uint32_t x = 0; x < *w; ++x) {
        std::memcpy(bytes->data() + y * out_line + x * keep,
                    row.data() + x * px, keep);
      }
    }
  }
  TIFFClose(tif);
  return ok;
}

inline DepthImage LoadDepth(const std::string& frame) {
  DepthImage d;
  std::vector<uint8_t> bytes;
  const auto path =
      testing::DataPath(std::string(kTiffDir) + "/" + frame + "_depth.tiff");
  EXPECT_TRUE(LoadTiff(path.string(), 16, 1, &d.width, &d.height, &bytes))
      << path;
  d.data.resize(bytes.size() / 2);
  std::memcpy(d.data.data(), bytes.data(),
              bytes.size());  // host order from libtiff
  return d;
}

inline ColorImage LoadColor(const std::string& frame) {
  ColorImage c;
  const auto path =
      testing::DataPath(std::string(kTiffDir) + "/" + frame + "_rgb.tiff");
  EXPECT_TRUE(LoadTiff(path.string(), 8, 3, &c.width, &c.height, &c.rgb))
      << path;
  return c;
}

}  // namespace mugshot::wire
