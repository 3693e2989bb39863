// Reading and writing the CLI's image files with libpng, libtiff and
// turbojpeg (image_io.h).
#include "image_io.h"

#include <png.h>
#include <tiffio.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cctype>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <memory>
#include <vector>

namespace mugshot::cli {
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string Extension(const std::string& path) {
  const size_t dot = path.find_last_of('.');
  return dot == std::string::npos ? "" : Lower(path.substr(dot + 1));
}

enum class Kind { kPng, kTiff, kJpeg, kOther };

Kind Sniff(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  unsigned char b[8] = {};
  f.read(reinterpret_cast<char*>(b), sizeof(b));
  if (f.gcount() >= 8 && png_sig_cmp(b, 0, 8) == 0) return Kind::kPng;
  if (f.gcount() >= 4 && ((b[0] == 'I' && b[1] == 'I' && b[2] == 42) ||
                          (b[0] == 'M' && b[1] == 'M' && b[3] == 42))) {
    return Kind::kTiff;
  }
  if (f.gcount() >= 3 && b[0] == 0xff && b[1] == 0xd8 && b[2] == 0xff) {
    return Kind::kJpeg;
  }
  return Kind::kOther;
}

Status Unreadable(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return InvalidArgumentError(std::strerror(errno));
  std::fclose(f);
  return OkStatus();
}

// ------------------------------------------------------------------ PNG

struct PngImage {
  uint32_t width = 0, height = 0;
  int channels = 0;  // after transforms
  int bit_depth = 0;
  std::vector<uint8_t> bytes;  // rows, host byte order for 16-bit
};

void PngError(png_structp png, png_const_charp msg) {
  auto* err = static_cast<std::string*>(png_get_error_ptr(png));
  *err = msg;
  png_longjmp(png, 1);
}
void PngWarning(png_structp, png_const_charp) {}

// keep16: keep 16-bit samples (depth); otherwise strip to 8 and expand to
// RGB (colour).
StatusOr<PngImage> ReadPng(const std::string& path, bool depth) {
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(
      std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!f) return InvalidArgumentError(std::strerror(errno));
  std::string error;
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &error,
                                           &PngError, &PngWarning);
  if (png == nullptr) return InternalError("libpng init failed");
  png_infop info = png_create_info_struct(png);
  PngImage img;
  std::vector<png_bytep> rows;
  // Nothing with a destructor may be created between setjmp and longjmp.
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return InvalidArgumentError("bad PNG: " + error);
  }
  png_init_io(png, f.get());
  png_read_info(png, info);
  const int color_type = png_get_color_type(png, info);
  const int bits = png_get_bit_depth(png, info);
  img.width = png_get_image_width(png, info);
  img.height = png_get_image_height(png, info);
  if (depth) {
    if (color_type != PNG_COLOR_TYPE_GRAY || bits != 16) {
      png_destroy_read_struct(&png, &info, nullptr);
      return InvalidArgumentError(
          "depth PNG must be 16-bit greyscale (got " + std::to_string(bits) +
          "-bit, colour type " + std::to_string(color_type) + ")");
    }
    png_set_swap(png);  // PNG is big-endian; we are little-endian hosts
  } else {
    if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
    if (color_type == PNG_COLOR_TYPE_GRAY ||
        color_type == PNG_COLOR_TYPE_GRAY_ALPHA) {
      if (bits < 8) png_set_expand_gray_1_2_4_to_8(png);
      png_set_gray_to_rgb(png);
    }
    if (bits == 16) png_set_strip_16(png);
    png_set_strip_alpha(png);
  }
  png_read_update_info(png, info);
  img.channels = png_get_channels(png, info);
  img.bit_depth = png_get_bit_depth(png, info);
  const size_t row_bytes = png_get_rowbytes(png, info);
  img.bytes.resize(row_bytes * img.height);
  rows.resize(img.height);
  for (uint32_t y = 0; y < img.height; ++y) rows[y] = &img.bytes[y * row_bytes];
  png_read_image(png, rows.data());
  png_read_end(png, nullptr);
  png_destroy_read_struct(&png, &info, nullptr);
  return img;
}

// ----------------------------------------------------------------- TIFF

struct TiffCloser {
  void operator()(TIFF* t) const { TIFFClose(t); }
};

StatusOr<wire::DepthImage> ReadTiffDepth(const std::string& path) {
  std::unique_ptr<TIFF, TiffCloser> tif(TIFFOpen(path.c_str(), "r"));
  if (!tif) return InvalidArgumentError("not a readable TIFF");
  uint32_t w = 0, h = 0;
  uint16_t bits = 0, spp = 1, fmt = SAMPLEFORMAT_UINT;
  TIFFGetField(tif.get(), TIFFTAG_IMAGEWIDTH, &w);
  TIFFGetField(tif.get(), TIFFTAG_IMAGELENGTH, &h);
  TIFFGetField(tif.get(), TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(tif.get(), TIFFTAG_SAMPLESPERPIXEL, &spp);
  TIFFGetFieldDefaulted(tif.get(), TIFFTAG_SAMPLEFORMAT, &fmt);
  if (bits != 16 || spp != 1 || fmt != SAMPLEFORMAT_UINT) {
    return InvalidArgumentError(
        "depth TIFF must be one unsigned 16-bit channel (got " +
        std::to_string(spp) + " x " + std::to_string(bits) + "-bit)");
  }
  if (TIFFIsTiled(tif.get())) {
    return InvalidArgumentError("tiled depth TIFFs are not supported");
  }
  if (static_cast<tmsize_t>(w) * 2 != TIFFScanlineSize(tif.get())) {
    return InvalidArgumentError("unexpected TIFF scanline size");
  }
  wire::DepthImage d;
  d.width = w;
  d.height = h;
  d.data.resize(static_cast<size_t>(w) * h);
  for (uint32_t y = 0; y < h; ++y) {
    if (TIFFReadScanline(tif.get(), &d.data[static_cast<size_t>(y) * w], y) <
        0) {
      return InvalidArgumentError("truncated TIFF at row " +
                                  std::to_string(y));
    }
  }
  return d;
}

StatusOr<wire::ColorImage> ReadTiffColor(const std::string& path) {
  std::unique_ptr<TIFF, TiffCloser> tif(TIFFOpen(path.c_str(), "r"));
  if (!tif) return InvalidArgumentError("not a readable TIFF");
  uint32_t w = 0, h = 0;
  TIFFGetField(tif.get(), TIFFTAG_IMAGEWIDTH, &w);
  TIFFGetField(tif.get(), TIFFTAG_IMAGELENGTH, &h);
  if (w == 0 || h == 0 || static_cast<uint64_t>(w) * h > (1u << 26)) {
    return InvalidArgumentError("implausible TIFF size");
  }
  std::vector<uint32_t> raster(static_cast<size_t>(w) * h);
  // RGBA reader handles every photometric/bit-depth combination for us.
  if (!TIFFReadRGBAImageOriented(tif.get(), w, h, raster.data(),
                                 ORIENTATION_TOPLEFT, 0)) {
    return InvalidArgumentError("colour TIFF could not be decoded");
  }
  wire::ColorImage c;
  c.width = w;
  c.height = h;
  c.rgb.resize(3 * raster.size());
  for (size_t i = 0; i < raster.size(); ++i) {
    c.rgb[3 * i] = TIFFGetR(raster[i]);
    c.rgb[3 * i + 1] = TIFFGetG(raster[i]);
    c.rgb[3 * i + 2] = TIFFGetB(raster[i]);
  }
  return c;
}

// ----------------------------------------------------------------- JPEG

StatusOr<wire::ColorImage> ReadJpeg(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::vector<unsigned char> buf((std::istreambuf_iterator<char>(f)),
                                 std::istreambuf_iterator<char>());
  tjhandle tj = tjInitDecompress();
  if (tj == nullptr) return InternalError("turbojpeg init failed");
  int w = 0, h = 0, subsamp = 0, cs = 0;
  if (tjDecompressHeader3(tj, buf.data(), buf.size(), &w, &h, &subsamp, &cs) !=
      0) {
    std::string e = tjGetErrorStr2(tj);
    tjDestroy(tj);
    return InvalidArgumentError("bad JPEG: " + e);
  }
  wire::ColorImage c;
  c.width = static_cast<uint32_t>(w);
  c.height = static_cast<uint32_t>(h);
  c.rgb.resize(3 * static_cast<size_t>(w) * h);
  const int rc = tjDecompress2(tj, buf.data(), buf.size(), c.rgb.data(), w, 0,
                               h, TJPF_RGB, 0);
  std::string e = rc != 0 ? tjGetErrorStr2(tj) : "";
  tjDestroy(tj);
  if (rc != 0) return InvalidArgumentError("bad JPEG: " + e);
  return c;
}

}  // namespace

StatusOr<wire::DepthImage> ReadDepthImage(const std::string& path) {
  MUGSHOT_RETURN_IF_ERROR(Unreadable(path));
  TIFFSetWarningHandler(nullptr);
  TIFFSetErrorHandler(nullptr);
  switch (Sniff(path)) {
    case Kind::kPng: {
      MUGSHOT_ASSIGN_OR_RETURN(PngImage png, ReadPng(path, /*depth=*/true));
      wire::DepthImage d;
      d.width = png.width;
      d.height = png.height;
      d.data.resize(static_cast<size_t>(png.width) * png.height);
      std::memcpy(d.data.data(), png.bytes.data(), 2 * d.data.size());
      return d;
    }
    case Kind::kTiff:
      return ReadTiffDepth(path);
    default:
      return InvalidArgumentError(
          "depth image must be a 16-bit PNG or TIFF (extension ." +
          Extension(path) + ")");
  }
}

StatusOr<wire::ColorImage> ReadColorImage(const std::string& path) {
  MUGSHOT_RETURN_IF_ERROR(Unreadable(path));
  TIFFSetWarningHandler(nullptr);
  TIFFSetErrorHandler(nullptr);
  switch (Sniff(path)) {
    case Kind::kPng: {
      MUGSHOT_ASSIGN_OR_RETURN(PngImage png, ReadPng(path, /*depth=*/false));
      if (png.channels != 3 || png.bit_depth != 8) {
        return InvalidArgumentError("unsupported PNG colour layout");
      }
      return wire::ColorImage{png.width, png.height, std::move(png.bytes)};
    }
    case Kind::kTiff:
      return ReadTiffColor(path);
    case Kind::kJpeg:
      return ReadJpeg(path);
    default:
      return InvalidArgumentError(
          "colour image must be PNG, TIFF or JPEG (extension ." +
          Extension(path) + ")");
  }
}

namespace {

// Writes a PNG of one row at a time: row(y, bytes) fills row y.
Status WritePng(const std::string& path, uint32_t width, uint32_t height,
                int bit_depth, int color_type, size_t row_bytes,
                const std::function<void(uint32_t, png_bytep)>& row) {
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(
      std::fopen(path.c_str(), "wb"), &std::fclose);
  if (!f) return InternalError(std::strerror(errno));
  std::string error;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &error,
                                            PngError, PngWarning);
  if (png == nullptr) return InternalError("png_create_write_struct failed");
  png_infop info = png_create_info_struct(png);
  std::vector<uint8_t> bytes(row_bytes);
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return InternalError(error);
  }
  png_init_io(png, f.get());
  png_set_IHDR(png, info, width, height, bit_depth, color_type,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (uint32_t y = 0; y < height; ++y) {
    row(y, bytes.data());
    png_write_row(png, bytes.data());
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return OkStatus();
}

}  // namespace

Status WriteRgbPng(const std::string& path, int width, int height,
                   const std::vector<uint8_t>& rgb) {
  if (width <= 0 || height <= 0 ||
      rgb.size() != static_cast<size_t>(width) * height * 3) {
    return InvalidArgumentError("image size does not match its pixels");
  }
  const size_t stride = 3 * static_cast<size_t>(width);
  return WritePng(path, static_cast<uint32_t>(width),
                  static_cast<uint32_t>(height), 8, PNG_COLOR_TYPE_RGB, stride,
                  [&](uint32_t y, png_bytep out) {
                    std::memcpy(out, rgb.data() + stride * y, stride);
                  });
}

Status WriteLabelPng(const std::string& path, uint32_t width, uint32_t height,
                     const client::ClassifyResult& result) {
  const size_t n = static_cast<size_t>(width) * height;
  if (n == 0) return InvalidArgumentError("empty image");
  std::vector<uint16_t> labels(n, 0);
  for (size_t k = 0; k < result.objects.size() && k < 65534; ++k) {
    for (uint32_t i : result.objects[k].indices) {
      if (i >= n) return InvalidArgumentError("object index outside the image");
      labels[i] = static_cast<uint16_t>(k + 1);
    }
  }
  return WritePng(path, width, height, 16, PNG_COLOR_TYPE_GRAY,
                  2 * static_cast<size_t>(width),
                  [&](uint32_t y, png_bytep out) {
                    for (uint32_t x = 0; x < width; ++x) {
                      const uint16_t v = labels[static_cast<size_t>(y) * width + x];
                      out[2 * x] = static_cast<uint8_t>(v >> 8);  // big-endian
                      out[2 * x + 1] = static_cast<uint8_t>(v & 0xff);
                    }
                  });
}

}  // namespace mugshot::cli
