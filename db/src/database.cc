// SQLite-backed model store. See database.h for the contract.
//
// Design notes (the why):
// - One connection, serialised by Impl::mu. SQLite is opened with
//   SQLITE_OPEN_NOMUTEX because our mutex already serialises every use of the
//   connection and its cached statements; SQLite's own mutex would be a second,
//   redundant lock.
// - WAL + synchronous=FULL: a write that returned OK has been fsync'ed to the
//   WAL, so it survives a process crash or power loss. NORMAL would only
//   protect against process crashes.
// - Writes that touch more than one row use BEGIN IMMEDIATE so the write lock
//   is taken up front; a deferred transaction that upgrades from read to write
//   can fail with SQLITE_BUSY without the busy handler being invoked.
// - Every statement that carries caller data uses bound parameters. Only
//   constant SQL (migrations, pragmas) goes through sqlite3_exec.
// - Floats are stored as little-endian IEEE-754 float32 blobs, written
//   byte by byte so the file format does not depend on the host's endianness.
//
// This file opens the store and holds the small calls: settings, derived
// entries, counts, size and the integrity check. The rest lives beside it:
// statement.h (statements, column and float codecs), database_impl.h (the
// connection), schema.cc (pragmas, migrations), view_rows.h (a view as a
// row), view_store.cc (the views) and change_log.cc (replication).
#include "mugshot/db/database.h"

#include <sqlite3.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "database_impl.h"
#include "mugshot/core/status.h"
#include "statement.h"

namespace mugshot::db {

using internal::ColumnBlob;
using internal::ColumnText;
using internal::Stmt;

Database::Database(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Database::~Database() = default;

StatusOr<std::unique_ptr<Database>> Database::Open(const std::string& path) {
  if (path.empty()) return InvalidArgumentError("database path is empty");
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->in_memory = path == ":memory:";
  const int flags =
      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &impl->db, flags, nullptr);
  if (rc != SQLITE_OK) {
    if ((rc & 0xFF) == SQLITE_CANTOPEN) {
      // Distinguish a path that can never work from a transient failure.
      namespace fs = std::filesystem;
      std::error_code ec;
      const fs::path p(path);
      const bool is_dir = fs::is_directory(p, ec);
      const bool parent_missing =
          p.has_parent_path() && !fs::exists(p.parent_path(), ec);
      if (is_dir || parent_missing) {
        return InvalidArgumentError(
            "cannot open database " + path + ": " +
            (is_dir ? "path is a directory" : "parent directory is missing"));
      }
    }
    return impl->Error(rc, "open");
  }
  MUGSHOT_RETURN_IF_ERROR(impl->Configure());
  MUGSHOT_RETURN_IF_ERROR(impl->Migrate());
  return std::unique_ptr<Database>(new Database(std::move(impl)));
}

const std::string& Database::path() const { return impl_->path; }

StatusOr<std::optional<std::string>> Database::GetSetting(
    const std::string& key) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st, impl_->Prepare("SELECT value FROM settings WHERE key = ?1"));
  st.Text(1, key);
  const int rc = st.Step();
  if (rc == SQLITE_ROW) {
    return std::optional<std::string>(ColumnText(st.get(), 0));
  }
  if (rc == SQLITE_DONE) return std::optional<std::string>();
  return impl_->Error(rc, "get setting");
}

Status Database::PutSetting(const std::string& key, const std::string& value) {
  if (key.empty()) return InvalidArgumentError("setting key is empty");
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st, impl_->Prepare("INSERT INTO settings(key, value) VALUES(?1, ?2) "
                              "ON CONFLICT(key) DO UPDATE SET "
                              "value = excluded.value"));
  st.Text(1, key);
  st.Text(2, value);
  const int rc = st.Step();
  if (rc != SQLITE_DONE) return impl_->Error(rc, "put setting");
  return OkStatus();
}

StatusOr<std::optional<DerivedEntry>> Database::GetDerived(
    const std::string& name) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st, impl_->Prepare("SELECT key, data FROM derived WHERE name = ?1"));
  st.Text(1, name);
  const int rc = st.Step();
  if (rc == SQLITE_ROW) {
    return std::optional<DerivedEntry>(
        DerivedEntry{ColumnText(st.get(), 0), ColumnBlob(st.get(), 1)});
  }
  if (rc == SQLITE_DONE) return std::optional<DerivedEntry>();
  return impl_->Error(rc, "get derived");
}

Status Database::PutDerived(const std::string& name, const std::string& key,
                            const std::string& data) {
  if (name.empty()) return InvalidArgumentError("derived entry name is empty");
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st, impl_->Prepare("INSERT INTO derived(name, key, data) "
                              "VALUES(?1, ?2, ?3) ON CONFLICT(name) DO UPDATE "
                              "SET key = excluded.key, data = excluded.data"));
  st.Text(1, name);
  st.Text(2, key);
  st.Blob(3, data);
  const int rc = st.Step();
  if (rc != SQLITE_DONE) return impl_->Error(rc, "put derived");
  return OkStatus();
}
StatusOr<int64_t> Database::ViewCount() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->QueryInt("SELECT COUNT(*) FROM views");
}

StatusOr<int64_t> Database::ObjectCount() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->QueryInt("SELECT COUNT(*) FROM objects");
}

int64_t Database::SizeBytes() const {
  if (impl_->in_memory) {
    std::lock_guard<std::mutex> lock(impl_->mu);
    auto pages = impl_->QueryInt("PRAGMA page_count");
    auto page_size = impl_->QueryInt("PRAGMA page_size");
    return pages.ok() && page_size.ok() ? *pages * *page_size : 0;
  }
  int64_t total = 0;
  for (const std::string& p : {impl_->path, impl_->path + "-wal"}) {
    std::error_code ec;
    const auto n = std::filesystem::file_size(p, ec);
    if (!ec) total += static_cast<int64_t>(n);
  }
  return total;
}

Status Database::IntegrityCheck() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  std::vector<std::string> problems;
  {
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st, impl_->Prepare("PRAGMA integrity_check"));
    for (;;) {
      const int rc = st.Step();
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW) return impl_->Error(rc, "integrity check");
      std::string line = ColumnText(st.get(), 0);
      if (line != "ok") problems.push_back(std::move(line));
    }
  }
  {
    // integrity_check does not look at foreign keys.
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st,
                             impl_->Prepare("PRAGMA foreign_key_check"));
    for (;;) {
      const int rc = st.Step();
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW) return impl_->Error(rc, "foreign key check");
      problems.push_back("foreign key violation in " + ColumnText(st.get(), 0) +
                         " row " +
                         std::to_string(sqlite3_column_int64(st.get(), 1)));
    }
  }
  if (problems.empty()) return OkStatus();
  std::string msg = "integrity check of " + impl_->path + " failed: ";
  for (size_t i = 0; i < problems.size() && i < 5; ++i) {
    if (i > 0) msg += "; ";
    msg += problems[i];
  }
  if (problems.size() > 5) {
    msg += "; and " + std::to_string(problems.size() - 5) + " more";
  }
  return DataLossError(msg);
}

StatusOr<Database::Durability> Database::GetDurability() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  Durability d;
  {
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st, impl_->Prepare("PRAGMA journal_mode"));
    const int rc = st.Step();
    if (rc != SQLITE_ROW) return impl_->Error(rc, "read journal_mode");
    d.journal_mode = ColumnText(st.get(), 0);
  }
  MUGSHOT_ASSIGN_OR_RETURN(int64_t sync, impl_->QueryInt("PRAGMA synchronous"));
  d.synchronous = static_cast<int>(sync);
  return d;
}

}  // namespace mugshot::db
