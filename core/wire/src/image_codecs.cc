// The stream codecs inside the wire payloads (codec_internal.h): zstd
// frames, the RVL word stream, JPEG through TurboJPEG and PNG through
// libpng. Their byte layouts are described at the top of codec.cc.
#include "codec_internal.h"

#include <png.h>
#include <turbojpeg.h>
#include <zstd.h>

#include <algorithm>
#include <csetjmp>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <string_view>

namespace mugshot::wire::internal {

constexpr uint32_t kZstdMagic = 0xFD2FB528u;

// --- zstd -------------------------------------------------------------------

struct ZstdDCtxDeleter {
  void operator()(ZSTD_DCtx* c) const { ZSTD_freeDCtx(c); }
};
struct ZstdCCtxDeleter {
  void operator()(ZSTD_CCtx* c) const { ZSTD_freeCCtx(c); }
};

StatusOr<std::string> ZstdCompress(const void* data, size_t size, int level) {
  std::string out(ZSTD_compressBound(size), '\0');
  std::unique_ptr<ZSTD_CCtx, ZstdCCtxDeleter> cctx(ZSTD_createCCtx());
  if (!cctx) return InternalError("zstd: cannot create compression context");
  const size_t n =
      ZSTD_compressCCtx(cctx.get(), out.data(), out.size(), data, size, level);
  if (ZSTD_isError(n)) {
    return InternalError(std::string("zstd compression failed: ") +
                         ZSTD_getErrorName(n));
  }
  out.resize(n);
  return out;
}

// Validates that `bytes` is exactly one zstd frame with a recorded content
// size and returns that size. Nothing is allocated here, so a frame that
// declares gigabytes costs nothing.
StatusOr<uint64_t> ZstdFrameContentSize(const char* what,
                                        std::string_view bytes) {
  if (bytes.size() < 4 || GetU32(Bytes(bytes)) != kZstdMagic) {
    return InvalidArgumentError(std::string(what) +
                                ": not a zstd frame (bad magic or truncated, " +
                                Str(bytes.size()) + " bytes)");
  }
  const unsigned long long content =
      ZSTD_getFrameContentSize(bytes.data(), bytes.size());
  if (content == ZSTD_CONTENTSIZE_ERROR) {
    return InvalidArgumentError(std::string(what) +
                                ": zstd frame header is corrupt or truncated");
  }
  if (content == ZSTD_CONTENTSIZE_UNKNOWN) {
    return InvalidArgumentError(
        std::string(what) +
        ": zstd frame does not record its content size (refused: cannot "
        "bound the decompressed size)");
  }
  const size_t frame = ZSTD_findFrameCompressedSize(bytes.data(), bytes.size());
  if (ZSTD_isError(frame)) {
    return InvalidArgumentError(std::string(what) + ": zstd frame truncated (" +
                                ZSTD_getErrorName(frame) + ")");
  }
  if (frame != bytes.size()) {
    return InvalidArgumentError(std::string(what) + ": " +
                                Str(bytes.size() - frame) +
                                " trailing bytes after the zstd frame");
  }
  return static_cast<uint64_t>(content);
}

// Decompresses into `dst` of exactly `expected` bytes (already validated
// equal to the frame's content size).
Status ZstdDecompressExact(const char* what, std::string_view bytes, void* dst,
                           size_t expected) {
  std::unique_ptr<ZSTD_DCtx, ZstdDCtxDeleter> dctx(ZSTD_createDCtx());
  if (!dctx) return InternalError("zstd: cannot create decompression context");
  const size_t n = ZSTD_decompressDCtx(dctx.get(), dst, expected, bytes.data(),
                                       bytes.size());
  if (ZSTD_isError(n)) {
    return InvalidArgumentError(
        std::string(what) +
        ": zstd decompression failed: " + ZSTD_getErrorName(n));
  }
  if (n != expected) {
    return InvalidArgumentError(std::string(what) +
                                ": payload truncated: expected " +
                                Str(expected) + " bytes, decoded " + Str(n));
  }
  return OkStatus();
}

// --- RVL --------------------------------------------------------------------

class RvlWriter {
 public:
  explicit RvlWriter(std::string& out) : out_(out) {}
  void Put(uint32_t value) {
    do {
      uint32_t nibble = value & 0x7;
      value >>= 3;
      if (value) nibble |= 0x8;
      word_ = (word_ << 4) | nibble;
      if (++nibbles_ == 8) Flush();
    } while (value);
  }
  void Finish() {
    if (nibbles_) {
      word_ <<= 4 * (8 - nibbles_);
      Flush();
    }
  }

 private:
  void Flush() {
    PutU32(out_, word_);
    word_ = 0;
    nibbles_ = 0;
  }
  std::string& out_;
  uint32_t word_ = 0;
  int nibbles_ = 0;
};

// Bounds-checked RVL reader: never reads past `size` bytes, rejects values
// that do not fit 32 bits.
class RvlReader {
 public:
  RvlReader(const unsigned char* data, size_t size)
      : p_(data), end_(data + size) {}

  bool Get(uint32_t* value) {
    uint64_t v = 0;
    for (int shift = 0;; shift += 3) {
      if (shift > 32) return false;  // more than 11 nibbles: not a uint32
      if (nibbles_ == 0) {
        if (end_ - p_ < 4) return false;
        word_ = GetU32(p_);
        p_ += 4;
        nibbles_ = 8;
      }
      const uint32_t nibble = word_ >> 28;
      word_ <<= 4;
      --nibbles_;
      v |= uint64_t{nibble & 0x7} << shift;
      if (!(nibble & 0x8)) break;
    }
    if (v > std::numeric_limits<uint32_t>::max()) return false;
    *value = static_cast<uint32_t>(v);
    return true;
  }
  // True when the stream ended exactly: no more words and zero padding.
  bool AtCleanEnd() const { return p_ == end_ && word_ == 0; }
  size_t remaining_bytes() const { return static_cast<size_t>(end_ - p_); }

 private:
  const unsigned char* p_;
  const unsigned char* end_;
  uint32_t word_ = 0;
  int nibbles_ = 0;
};

std::string RvlEncode(const uint16_t* in, size_t n) {
  std::string out;
  out.reserve(n);  // typical RVL output on Kinect frames is < 1 byte/pixel
  RvlWriter w(out);
  size_t i = 0;
  uint16_t previous = 0;
  while (i < n) {
    size_t zeros = 0;
    while (i < n && in[i] == 0) ++i, ++zeros;
    w.Put(static_cast<uint32_t>(zeros));
    size_t nonzeros = 0;
    while (i + nonzeros < n && in[i + nonzeros] != 0) ++nonzeros;
    w.Put(static_cast<uint32_t>(nonzeros));
    for (size_t k = 0; k < nonzeros; ++k, ++i) {
      const int32_t delta = int32_t{in[i]} - int32_t{previous};
      w.Put((static_cast<uint32_t>(delta) << 1) ^
            static_cast<uint32_t>(delta >> 31));
      previous = in[i];
    }
  }
  w.Finish();
  return out;
}

Status RvlDecode(const unsigned char* data, size_t size, uint16_t* out,
                 size_t n) {
  if (size % 4 != 0) {
    return InvalidArgumentError("rvl depth: stream length " + Str(size) +
                                " is not a whole number of 32-bit words");
  }
  RvlReader r(data, size);
  size_t done = 0;
  int32_t previous = 0;
  auto truncated = [&]() {
    return InvalidArgumentError("rvl depth: payload truncated: expected " +
                                Str(n) + " values, decoded " + Str(done));
  };
  while (done < n) {
    uint32_t zeros, nonzeros;
    if (!r.Get(&zeros)) return truncated();
    if (zeros > n - done) {
      return InvalidArgumentError("rvl depth: zero run of " + Str(zeros) +
                                  " overruns the image at value " + Str(done) +
                                  " of " + Str(n));
    }
    std::fill(out + done, out + done + zeros, uint16_t{0});
    done += zeros;
    if (!r.Get(&nonzeros)) return truncated();
    if (nonzeros > n - done) {
      return InvalidArgumentError("rvl depth: value run of " + Str(nonzeros) +
                                  " overruns the image at value " + Str(done) +
                                  " of " + Str(n));
    }
    for (uint32_t k = 0; k < nonzeros; ++k) {
      uint32_t zz;
      if (!r.Get(&zz)) return truncated();
      const int64_t delta =
          static_cast<int64_t>(zz >> 1) ^ -static_cast<int64_t>(zz & 1);
      const int64_t current = previous + delta;
      if (current < 0 || current > 65535) {
        return InvalidArgumentError("rvl depth: value " + Str(done) +
                                    " decodes outside 0..65535");
      }
      out[done++] = static_cast<uint16_t>(current);
      previous = static_cast<int32_t>(current);
    }
  }
  if (!r.AtCleanEnd()) {
    return InvalidArgumentError("rvl depth: " + Str(r.remaining_bytes()) +
                                " trailing bytes or non-zero padding after " +
                                Str(n) + " values");
  }
  return OkStatus();
}

// --- JPEG -------------------------------------------------------------------

struct TjDeleter {
  void operator()(void* h) const { tjDestroy(h); }
};
using TjHandle = std::unique_ptr<void, TjDeleter>;

std::string TjError(tjhandle h) { return tjGetErrorStr2(h); }

StatusOr<std::string> JpegEncode(const ColorImage& c, int quality) {
  if (quality < 1 || quality > 100) {
    return InvalidArgumentError("jpeg colour: quality " + Str(quality) +
                                " outside [1, 100]");
  }
  TjHandle h(tjInitCompress());
  if (!h) return InternalError("jpeg colour: tjInitCompress failed");
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(h.get(), c.rgb.data(), static_cast<int>(c.width),
                             0, static_cast<int>(c.height), TJPF_RGB, &buf,
                             &size, TJSAMP_420, quality, TJFLAG_ACCURATEDCT);
  if (rc != 0) {
    if (buf) tjFree(buf);
    return InternalError("jpeg colour: compression failed: " +
                         TjError(h.get()));
  }
  std::string out(reinterpret_cast<const char*>(buf), size);
  tjFree(buf);
  return out;
}

StatusOr<ColorImage> JpegDecode(std::string_view bytes, uint32_t width,
                                uint32_t height) {
  // The decoder tolerates bytes after EOI; we don't, so that a payload has
  // one meaning (and truncation is caught even when libjpeg would pad).
  if (bytes.size() < 4 || Bytes(bytes)[0] != 0xFF || Bytes(bytes)[1] != 0xD8) {
    return InvalidArgumentError("jpeg colour: not a JPEG stream (no SOI, " +
                                Str(bytes.size()) + " bytes)");
  }
  if (Bytes(bytes)[bytes.size() - 2] != 0xFF ||
      Bytes(bytes)[bytes.size() - 1] != 0xD9) {
    return InvalidArgumentError(
        "jpeg colour: stream does not end with EOI (truncated or trailing "
        "bytes)");
  }
  if (bytes.size() > std::numeric_limits<unsigned long>::max()) {
    return InvalidArgumentError("jpeg colour: payload too large");
  }
  TjHandle h(tjInitDecompress());
  if (!h) return InternalError("jpeg colour: tjInitDecompress failed");
  int w = 0, hgt = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(h.get(), Bytes(bytes), bytes.size(), &w, &hgt,
                          &subsamp, &colorspace) != 0) {
    return InvalidArgumentError("jpeg colour: bad header: " + TjError(h.get()));
  }
  if (w <= 0 || hgt <= 0 || static_cast<uint32_t>(w) != width ||
      static_cast<uint32_t>(hgt) != height) {
    return InvalidArgumentError("jpeg colour: image is " + Str(w) + "x" +
                                Str(hgt) + ", declared " + Str(width) + "x" +
                                Str(height));
  }
  ColorImage img;
  img.width = width;
  img.height = height;
  img.rgb.resize(size_t{width} * height * 3);
  if (tjDecompress2(
          h.get(), Bytes(bytes), bytes.size(), img.rgb.data(), w, 0, hgt,
          TJPF_RGB,
          TJFLAG_ACCURATEDCT | TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS) != 0) {
    return InvalidArgumentError("jpeg colour: decoding failed: " +
                                TjError(h.get()));
  }
  return img;
}

// --- PNG --------------------------------------------------------------------
//
// libpng reports errors by longjmp. The functions that call setjmp hold only
// trivially destructible locals so that the jump skips no destructor; C++
// objects live in the callers.

struct PngIo {
  const unsigned char* data = nullptr;
  size_t size = 0;
  size_t pos = 0;
  std::string* out = nullptr;  // encoder sink
  char error[256] = {0};
};

void PngError(png_structp png, png_const_charp msg) {
  auto* io = static_cast<PngIo*>(png_get_error_ptr(png));
  if (io) std::snprintf(io->error, sizeof(io->error), "%s", msg);
  png_longjmp(png, 1);
}

void PngWarning(png_structp, png_const_charp) {}

void PngRead(png_structp png, png_bytep dst, png_size_t n) {
  auto* io = static_cast<PngIo*>(png_get_io_ptr(png));
  if (n > io->size - io->pos) {
    png_error(png, "payload truncated");
  }
  std::memcpy(dst, io->data + io->pos, n);
  io->pos += n;
}

void PngWrite(png_structp png, png_bytep src, png_size_t n) {
  auto* io = static_cast<PngIo*>(png_get_io_ptr(png));
  io->out->append(reinterpret_cast<const char*>(src), n);
}

void PngFlush(png_structp) {}

// Returns false on error (message in io->error).
bool PngWriteImage(png_structp png, png_infop info, const uint8_t* rgb,
                   uint32_t width, uint32_t height) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_IHDR(png, info, width, height, 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  // Level 3 is ~2x faster than the default 6 and within ~2% of its size on
  // camera images.
  png_set_compression_level(png, 3);
  png_write_info(png, info);
  for (uint32_t y = 0; y < height; ++y) {
    png_write_row(png, const_cast<png_bytep>(rgb + size_t{y} * width * 3));
  }
  png_write_end(png, info);
  return true;
}

StatusOr<std::string> PngEncode(const ColorImage& c) {
  std::string out;
  PngIo io;
  io.out = &out;
  png_structp png =
      png_create_write_struct(PNG_LIBPNG_VER_STRING, &io, PngError, PngWarning);
  if (!png) return InternalError("png colour: cannot create writer");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    return InternalError("png colour: cannot create info");
  }
  png_set_write_fn(png, &io, PngWrite, PngFlush);
  const bool ok = PngWriteImage(png, info, c.rgb.data(), c.width, c.height);
  png_destroy_write_struct(&png, &info);
  if (!ok)
    return InternalError(std::string("png colour: encoding failed: ") +
                         io.error);
  return out;
}

// Reads and validates IHDR. Returns false on a libpng error.
bool PngReadHeader(png_structp png, png_infop info, png_uint_32* w,
                   png_uint_32* h, int* depth, int* color, int* interlace) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_info(png, info);
  png_get_IHDR(png, info, w, h, depth, color, interlace, nullptr, nullptr);
  return true;
}

bool PngReadPixels(png_structp png, png_infop info, uint8_t* rgb,
                   uint32_t width, uint32_t height) {
  if (setjmp(png_jmpbuf(png))) return false;
  for (uint32_t y = 0; y < height; ++y) {
    png_read_row(png, rgb + size_t{y} * width * 3, nullptr);
  }
  png_read_end(png, info);
  return true;
}

StatusOr<ColorImage> PngDecode(std::string_view bytes, uint32_t width,
                               uint32_t height) {
  if (bytes.size() < 8 || png_sig_cmp(Bytes(bytes), 0, 8) != 0) {
    return InvalidArgumentError(
        "png colour: not a PNG stream (bad signature, " + Str(bytes.size()) +
        " bytes)");
  }
  PngIo io;
  io.data = Bytes(bytes);
  io.size = bytes.size();
  png_structp png =
      png_create_read_struct(PNG_LIBPNG_VER_STRING, &io, PngError, PngWarning);
  if (!png) return InternalError("png colour: cannot create reader");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return InternalError("png colour: cannot create info");
  }
  struct Guard {
    png_structp* png;
    png_infop* info;
    ~Guard() { png_destroy_read_struct(png, info, nullptr); }
  } guard{&png, &info};
  png_set_read_fn(png, &io, PngRead);
  // Belt and braces: libpng itself refuses larger images and ancillary
  // chunks (zTXt/iCCP bombs) beyond 1 MiB.
  png_set_user_limits(png, width, height);
  png_set_chunk_malloc_max(png, 1u << 20);
  png_set_crc_action(png, PNG_CRC_ERROR_QUIT, PNG_CRC_ERROR_QUIT);

  png_uint_32 w = 0, h = 0;
  int depth = 0, color = 0, interlace = 0;
  if (!PngReadHeader(png, info, &w, &h, &depth, &color, &interlace)) {
    return InvalidArgumentError(std::string("png colour: bad header: ") +
                                io.error);
  }
  if (w != width || h != height) {
    return InvalidArgumentError("png colour: image is " + Str(w) + "x" +
                                Str(h) + ", declared " + Str(width) + "x" +
                                Str(height));
  }
  if (depth != 8 || color != PNG_COLOR_TYPE_RGB ||
      interlace != PNG_INTERLACE_NONE) {
    return InvalidArgumentError(
        "png colour: need 8-bit non-interlaced RGB, got bit depth " +
        Str(depth) + " colour type " + Str(color) + " interlace " +
        Str(interlace));
  }
  ColorImage img;
  img.width = width;
  img.height = height;
  img.rgb.resize(size_t{width} * height * 3);
  if (!PngReadPixels(png, info, img.rgb.data(), width, height)) {
    return InvalidArgumentError(std::string("png colour: decoding failed: ") +
                                io.error);
  }
  if (io.pos != io.size) {
    return InvalidArgumentError("png colour: " + Str(io.size - io.pos) +
                                " trailing bytes after IEND");
  }
  return img;
}

}  // namespace mugshot::wire::internal
