// The float32 blob codec and the column readers (statement.h).
#include "statement.h"

#include <sqlite3.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

namespace mugshot::db::internal {

std::string EncodeFloats(const std::vector<float>& values) {
  std::string out(values.size() * 4, '\0');
  for (size_t i = 0; i < values.size(); ++i) {
    uint32_t bits;
    std::memcpy(&bits, &values[i], 4);
    for (int b = 0; b < 4; ++b) {
      out[i * 4 + b] = static_cast<char>((bits >> (8 * b)) & 0xFFu);
    }
  }
  return out;
}

std::vector<float> DecodeFloats(const unsigned char* data, size_t bytes) {
  std::vector<float> out(bytes / 4);
  for (size_t i = 0; i < out.size(); ++i) {
    uint32_t bits = 0;
    for (int b = 0; b < 4; ++b) {
      bits |= static_cast<uint32_t>(data[i * 4 + b]) << (8 * b);
    }
    std::memcpy(&out[i], &bits, 4);
  }
  return out;
}

bool AllFinite(const std::vector<float>& v) {
  for (float x : v) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

std::string ColumnText(sqlite3_stmt* s, int col) {
  // Order matters: column_text may convert, column_bytes then reports the
  // converted length.
  const unsigned char* p = sqlite3_column_text(s, col);
  const int n = sqlite3_column_bytes(s, col);
  if (p == nullptr || n <= 0) return {};
  return std::string(reinterpret_cast<const char*>(p), static_cast<size_t>(n));
}

std::string ColumnBlob(sqlite3_stmt* s, int col) {
  const void* p = sqlite3_column_blob(s, col);
  const int n = sqlite3_column_bytes(s, col);
  if (p == nullptr || n <= 0) return {};
  return std::string(static_cast<const char*>(p), static_cast<size_t>(n));
}

StatusOr<std::vector<float>> ColumnFloats(sqlite3_stmt* s, int col,
                                          int64_t view_id, const char* what,
                                          long want_floats,
                                          size_t multiple_of) {
  const auto* p =
      static_cast<const unsigned char*>(sqlite3_column_blob(s, col));
  const int n = sqlite3_column_bytes(s, col);
  const size_t bytes = (p == nullptr || n < 0) ? 0 : static_cast<size_t>(n);
  const bool bad_len = want_floats >= 0
                           ? bytes != static_cast<size_t>(want_floats) * 4
                           : bytes % (4 * multiple_of) != 0;
  if (bad_len) {
    return DataLossError("view " + std::to_string(view_id) + ": " + what +
                         " blob has " + std::to_string(bytes) +
                         " bytes, which is not a valid length");
  }
  std::vector<float> out = DecodeFloats(p, bytes);
  if (!AllFinite(out)) {
    return DataLossError("view " + std::to_string(view_id) + ": " + what +
                         " blob holds non-finite values");
  }
  return out;
}

}  // namespace mugshot::db::internal
