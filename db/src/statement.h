// The SQLite side of the store's rows, shared by its files: the cached
// statement wrapper (Stmt), the column readers, and the float32 blob codec
// (little-endian IEEE-754, written byte by byte so the file format does not
// depend on the host's endianness). Internal to mugshot::db.
#pragma once

#include <sqlite3.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot::db::internal {

// float32 little-endian blob of `values` (4 bytes each).
std::string EncodeFloats(const std::vector<float>& values);
// The inverse of EncodeFloats: bytes / 4 floats (a trailing partial float is
// ignored).
std::vector<float> DecodeFloats(const unsigned char* data, size_t bytes);
// True when no value is NaN or +-Inf (an empty vector is all finite).
bool AllFinite(const std::vector<float>& v);

// A borrowed cached statement. Resets it on destruction so the next user gets
// it clean and read transactions are not kept open by a half-stepped cursor.
// Bind errors are remembered and reported by the next Step().
class Stmt {
 public:
  explicit Stmt(sqlite3_stmt* s) : s_(s) {}
  Stmt(Stmt&& o) noexcept : s_(std::exchange(o.s_, nullptr)), rc_(o.rc_) {}
  Stmt& operator=(Stmt&&) = delete;
  Stmt(const Stmt&) = delete;
  ~Stmt() {
    if (s_ != nullptr) {
      sqlite3_reset(s_);
      sqlite3_clear_bindings(s_);
    }
  }

  void Int(int i, int64_t v) { Keep(sqlite3_bind_int64(s_, i, v)); }
  void Real(int i, double v) { Keep(sqlite3_bind_double(s_, i, v)); }
  void Text(int i, const std::string& v) {
    Keep(sqlite3_bind_text64(s_, i, v.data(), v.size(), SQLITE_TRANSIENT,
                             SQLITE_UTF8));
  }
  // An empty blob must not become NULL (sqlite3_bind_blob(nullptr) does).
  void Blob(int i, const std::string& v) {
    if (v.empty()) {
      Keep(sqlite3_bind_zeroblob(s_, i, 0));
    } else {
      Keep(sqlite3_bind_blob64(s_, i, v.data(), v.size(), SQLITE_TRANSIENT));
    }
  }

  // SQLITE_ROW, SQLITE_DONE or an error code.
  int Step() {
    if (rc_ != SQLITE_OK) return rc_;
    return sqlite3_step(s_);
  }
  sqlite3_stmt* get() const { return s_; }

 private:
  void Keep(int rc) {
    if (rc_ == SQLITE_OK) rc_ = rc;
  }
  sqlite3_stmt* s_;
  int rc_ = SQLITE_OK;
};

// Column readers of a stepped statement. An SQL NULL or empty value reads
// as an empty string.
std::string ColumnText(sqlite3_stmt* s, int col);
std::string ColumnBlob(sqlite3_stmt* s, int col);

// Decodes a float32 blob column, checking its length. want_floats < 0: any
// multiple of `multiple_of` floats.
StatusOr<std::vector<float>> ColumnFloats(sqlite3_stmt* s, int col,
                                          int64_t view_id, const char* what,
                                          long want_floats,
                                          size_t multiple_of = 1);

}  // namespace mugshot::db::internal
