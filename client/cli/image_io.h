// Image files for the CLI's RGB-D input: 16-bit depth from PNG or TIFF, and
// 8-bit colour from PNG, TIFF or JPEG. CLI-only (libpng/libtiff/turbojpeg
// stay out of the client library). Errors are kInvalidArgument with a reason
// that does not repeat the path (the caller prefixes it).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mugshot/client/types.h"
#include "mugshot/core/status.h"
#include "mugshot/wire/codec.h"

namespace mugshot::cli {

// Single-channel, 16 bits per sample, unsigned (raw sensor counts).
StatusOr<wire::DepthImage> ReadDepthImage(const std::string& path);
// Grey, RGB or RGBA (alpha dropped), 8 or 16 bits (16 reduced to 8).
StatusOr<wire::ColorImage> ReadColorImage(const std::string& path);

// Writes 8-bit RGB (3 bytes per pixel, row-major) as a PNG file.
// kInvalidArgument if the sizes disagree, kInternal if the file cannot be
// written (the message does not repeat the path).
Status WriteRgbPng(const std::string& path, int width, int height,
                   const std::vector<uint8_t>& rgb);

// Writes a 16-bit grey PNG of width x height: pixel v * width + u holds
// k + 1 when it is one of result.objects[k]'s indices, else 0 (objects
// past 65534 are left out). kInvalidArgument if an index lies outside the
// image.
Status WriteLabelPng(const std::string& path, uint32_t width, uint32_t height,
                     const client::ClassifyResult& result);

}  // namespace mugshot::cli
