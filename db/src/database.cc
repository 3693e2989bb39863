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
#include "mugshot/db/database.h"

#include <sqlite3.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <system_error>
#include <unordered_map>
#include <utility>

#include "mugshot/core/descriptor.h"

namespace mugshot::db {
namespace {

constexpr int kBusyTimeoutMs = 5000;
// PRAGMA application_id marks the file as ours ("MUGS"), so we refuse to add
// our tables to some other program's SQLite database.
constexpr int32_t kApplicationId = 0x4D554753;
constexpr size_t kPlaneCoefficients = 4;  // a x + b y + c z + d = 0

// Ordered schema migrations. Step i takes user_version from i to i+1 and runs
// inside one transaction together with the user_version bump, so a crash
// leaves either the old or the new schema. Never edit a released step: append
// a new one. (PRAGMA foreign_keys cannot change inside a transaction; a step
// that rebuilds a table must keep that in mind.)
constexpr const char* kMigrations[] = {
    // v1: initial schema.
    R"sql(
CREATE TABLE objects (
  id         INTEGER PRIMARY KEY,
  name       TEXT    NOT NULL UNIQUE,
  created_ms INTEGER NOT NULL
);
-- AUTOINCREMENT: view ids are handed to the in-memory index and to clients;
-- never reuse the id of a deleted view.
CREATE TABLE views (
  id                INTEGER PRIMARY KEY AUTOINCREMENT,
  object_id         INTEGER NOT NULL
                    REFERENCES objects(id) ON DELETE CASCADE,
  content_hash      TEXT    NOT NULL,
  vfh               BLOB    NOT NULL,
  color             BLOB    NOT NULL,
  height_m          REAL    NOT NULL,
  major_m           REAL    NOT NULL,
  minor_m           REAL    NOT NULL,
  plane_known       INTEGER NOT NULL,
  range_m           REAL    NOT NULL,
  num_points        INTEGER NOT NULL,
  cluster           BLOB    NOT NULL,
  cluster_points    INTEGER NOT NULL,
  cluster_quantum_m REAL    NOT NULL,
  plane             BLOB    NOT NULL,
  metadata          TEXT    NOT NULL,
  created_ms        INTEGER NOT NULL,
  UNIQUE (object_id, content_hash)
);
CREATE TABLE settings (
  key   TEXT PRIMARY KEY,
  value TEXT NOT NULL
);
)sql",
    // v2: the change log read replicas follow (Database::ChangesSince). Every
    // view insert and delete appends one row in its own transaction. Views
    // stored before v2 are logged as adds, in id order, so an existing
    // database can be replicated from the start.
    R"sql(
CREATE TABLE changes (
  seq        INTEGER PRIMARY KEY AUTOINCREMENT,
  kind       TEXT    NOT NULL CHECK (kind IN ('add_view', 'delete_view')),
  view_id    INTEGER NOT NULL,
  object     TEXT    NOT NULL,
  created_ms INTEGER NOT NULL
);
INSERT INTO changes(kind, view_id, object, created_ms)
  SELECT 'add_view', v.id, o.name, v.created_ms
  FROM views v JOIN objects o ON o.id = v.object_id ORDER BY v.id;
)sql",
    // v3: data derived from the views and costly to recompute at startup
    // (mugshotd's prepared-models snapshot: the index's lists and the
    // classifier's calibration). A cache, never the source of truth: the
    // triggers empty it whenever a view is inserted, changed or deleted
    // (cascades from objects included), whoever writes the file.
    R"sql(
CREATE TABLE derived (
  name TEXT PRIMARY KEY,
  key  TEXT NOT NULL,
  data BLOB NOT NULL
);
CREATE TRIGGER views_insert_derived AFTER INSERT ON views
  BEGIN DELETE FROM derived; END;
CREATE TRIGGER views_update_derived AFTER UPDATE ON views
  BEGIN DELETE FROM derived; END;
CREATE TRIGGER views_delete_derived AFTER DELETE ON views
  BEGIN DELETE FROM derived; END;
)sql",
};
constexpr int kSchemaVersion =
    static_cast<int>(sizeof(kMigrations) / sizeof(kMigrations[0]));

int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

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

// Used only when the caller left content_hash empty: a stable digest of what
// makes the view distinct, so duplicates are still detected.
std::string DeriveContentHash(const StoredView& v) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a 64
  auto mix = [&h](const std::string& bytes) {
    for (unsigned char c : bytes) {
      h ^= c;
      h *= 1099511628211ull;
    }
    // Length separator so ("ab","c") and ("a","bc") differ.
    for (int b = 0; b < 8; ++b) {
      h ^= (bytes.size() >> (8 * b)) & 0xFFu;
      h *= 1099511628211ull;
    }
  };
  mix(v.cluster_blob);
  mix(EncodeFloats(v.descriptor.vfh));
  mix(EncodeFloats(v.descriptor.color));
  char buf[32];
  std::snprintf(buf, sizeof(buf), "fnv1a64:%016llx",
                static_cast<unsigned long long>(h));
  return buf;
}

StatusOr<std::string> MetadataToJson(
    const std::map<std::string, std::string>& metadata) {
  try {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& [k, v] : metadata) j[k] = v;
    // strict: refuse invalid UTF-8 instead of silently altering it.
    return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::strict);
  } catch (const nlohmann::json::exception& e) {
    return InvalidArgumentError(std::string("metadata is not valid UTF-8: ") +
                                e.what());
  }
}

Status ValidateView(const StoredView& v) {
  if (v.object.empty()) return InvalidArgumentError("object name is empty");
  MUGSHOT_RETURN_IF_ERROR(ValidateDescriptor(v.descriptor));
  if (!v.plane.empty() && v.plane.size() != kPlaneCoefficients) {
    return InvalidArgumentError("plane has " + std::to_string(v.plane.size()) +
                                " values, want 0 or 4");
  }
  if (!AllFinite(v.plane)) return InvalidArgumentError("plane is not finite");
  if (!std::isfinite(v.cluster_quantum_m) || v.cluster_quantum_m < 0.0f) {
    return InvalidArgumentError("cluster_quantum_m must be finite and >= 0");
  }
  if (v.created_unix_ms < 0) {
    return InvalidArgumentError("created_unix_ms is negative");
  }
  return OkStatus();
}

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

// Decodes a float32 blob column, checking its length. want_floats < 0: any
// multiple of `multiple_of` floats.
StatusOr<std::vector<float>> ColumnFloats(sqlite3_stmt* s, int col,
                                          int64_t view_id, const char* what,
                                          long want_floats,
                                          size_t multiple_of = 1) {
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

// Column layout shared by the two SELECTs below.
#define MUGSHOT_VIEW_COLUMNS(cluster_expr)                            \
  "SELECT v.id, o.name, v.content_hash, v.vfh, v.color, v.height_m, " \
  "v.major_m, v.minor_m, v.plane_known, v.range_m, "                  \
  "v.num_points, " cluster_expr                                       \
  ", v.cluster_points, v.cluster_quantum_m, v.plane, v.metadata, "    \
  "v.created_ms FROM views v JOIN objects o ON o.id = v.object_id "

constexpr const char* kSelectAllWithBlob =
    MUGSHOT_VIEW_COLUMNS("v.cluster") "ORDER BY v.id";
constexpr const char* kSelectAllNoBlob =
    MUGSHOT_VIEW_COLUMNS("NULL") "ORDER BY v.id";
constexpr const char* kSelectOneWithBlob =
    MUGSHOT_VIEW_COLUMNS("v.cluster") "WHERE v.id = ?1";
constexpr const char* kSelectOneNoBlob =
    MUGSHOT_VIEW_COLUMNS("NULL") "WHERE v.id = ?1";
#undef MUGSHOT_VIEW_COLUMNS

StatusOr<StoredView> RowToView(sqlite3_stmt* s) {
  StoredView v;
  v.id = sqlite3_column_int64(s, 0);
  const std::string where = "view " + std::to_string(v.id);
  v.object = ColumnText(s, 1);
  v.content_hash = ColumnText(s, 2);
  MUGSHOT_ASSIGN_OR_RETURN(v.descriptor.vfh,
                           ColumnFloats(s, 3, v.id, "vfh", kVfhBins));
  MUGSHOT_ASSIGN_OR_RETURN(v.descriptor.color,
                           ColumnFloats(s, 4, v.id, "color", -1, 3));
  v.descriptor.geometry.height_m =
      static_cast<float>(sqlite3_column_double(s, 5));
  v.descriptor.geometry.major_m =
      static_cast<float>(sqlite3_column_double(s, 6));
  v.descriptor.geometry.minor_m =
      static_cast<float>(sqlite3_column_double(s, 7));
  v.descriptor.geometry.plane_known = sqlite3_column_int64(s, 8) != 0;
  v.descriptor.range_m = static_cast<float>(sqlite3_column_double(s, 9));
  const int64_t num_points = sqlite3_column_int64(s, 10);
  if (num_points < 0 || num_points > INT32_MAX) {
    return DataLossError(where + ": num_points out of range");
  }
  v.descriptor.num_points = static_cast<int32_t>(num_points);
  v.cluster_blob = ColumnBlob(s, 11);
  const int64_t cluster_points = sqlite3_column_int64(s, 12);
  if (cluster_points < 0 || cluster_points > UINT32_MAX) {
    return DataLossError(where + ": cluster_points out of range");
  }
  v.cluster_points = static_cast<uint32_t>(cluster_points);
  v.cluster_quantum_m = static_cast<float>(sqlite3_column_double(s, 13));
  MUGSHOT_ASSIGN_OR_RETURN(v.plane, ColumnFloats(s, 14, v.id, "plane", -1));
  if (!v.plane.empty() && v.plane.size() != kPlaneCoefficients) {
    return DataLossError(where + ": plane blob has " +
                         std::to_string(v.plane.size()) + " floats");
  }
  const std::string metadata = ColumnText(s, 15);
  try {
    const nlohmann::json j = nlohmann::json::parse(metadata);
    if (!j.is_object()) {
      return DataLossError(where + ": metadata is not a JSON object");
    }
    for (const auto& [k, val] : j.items()) {
      if (!val.is_string()) {
        return DataLossError(where + ": metadata value of '" + k +
                             "' is not a string");
      }
      v.metadata.emplace(k, val.get<std::string>());
    }
  } catch (const nlohmann::json::exception& e) {
    return DataLossError(where + ": metadata is not valid JSON: " + e.what());
  }
  v.created_unix_ms = sqlite3_column_int64(s, 16);
  return v;
}

}  // namespace

struct Database::Impl {
  std::string path;
  bool in_memory = false;
  sqlite3* db = nullptr;
  // Guards db and cache, i.e. everything below. Held for the whole of each
  // public call, including ForEachView's callbacks.
  std::mutex mu;
  std::unordered_map<const char*, sqlite3_stmt*> cache;

  ~Impl() {
    for (auto& [sql, stmt] : cache) sqlite3_finalize(stmt);
    // close_v2 never fails with BUSY; it defers if something is still open.
    if (db != nullptr) sqlite3_close_v2(db);
  }

  // Maps an SQLite result code to our Status, naming the operation and file.
  // Must be called before anything else runs on the connection, since
  // sqlite3_errmsg reports the most recent call.
  Status Error(int rc, const std::string& what) const {
    const std::string detail =
        what + " (" + path +
        "): " + (db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    switch (rc & 0xFF) {
      case SQLITE_BUSY:
      case SQLITE_LOCKED:
        return UnavailableError("database busy: " + detail);
      case SQLITE_CORRUPT:
      case SQLITE_NOTADB:
        return DataLossError("database corrupt: " + detail);
      case SQLITE_CANTOPEN:
        return UnavailableError("cannot open database: " + detail);
      case SQLITE_FULL:
        return ResourceExhaustedError("disk full: " + detail);
      default:
        return InternalError(detail);
    }
  }

  // Statements are prepared once and cached for the connection's lifetime.
  // Keys are the addresses of our constant SQL strings.
  StatusOr<Stmt> Prepare(const char* sql) {
    auto it = cache.find(sql);
    if (it != cache.end()) return Stmt(it->second);
    sqlite3_stmt* stmt = nullptr;
    const int rc = sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT,
                                      &stmt, nullptr);
    if (rc != SQLITE_OK) return Error(rc, "prepare");
    cache.emplace(sql, stmt);
    return Stmt(stmt);
  }

  // Constant SQL only (no caller data).
  Status Exec(const char* sql) {
    const int rc = sqlite3_exec(db, sql, nullptr, nullptr, nullptr);
    if (rc != SQLITE_OK) return Error(rc, std::string("exec '") + sql + "'");
    return OkStatus();
  }

  // Runs a query that yields one integer (pragmas, counts).
  StatusOr<int64_t> QueryInt(const char* sql) {
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st, Prepare(sql));
    const int rc = st.Step();
    if (rc == SQLITE_ROW) return sqlite3_column_int64(st.get(), 0);
    if (rc == SQLITE_DONE) return InternalError(std::string("no row: ") + sql);
    return Error(rc, sql);
  }

  Status Configure();
  Status Migrate();

  // Appends to the change log; seq 0 lets SQLite pick the next one (the
  // writer), a positive seq keeps the writer's (a replica). Call inside the
  // transaction of the change itself.
  Status LogChange(int64_t seq, const char* kind, int64_t view_id,
                   const std::string& object);
  // The body of AddView and of a replicated add: id 0 lets SQLite pick the
  // id and treats a repeated (object, content_hash) as a duplicate; a
  // positive id is the writer's and any conflict is kFailedPrecondition.
  // Call inside a transaction.
  StatusOr<AddResult> InsertView(const StoredView& view, int64_t id);
  // Deletes the view, and its object when that was its last view. Call
  // inside a transaction.
  Status RemoveView(int64_t object_id, int64_t view_id);

  // RAII write transaction: rolls back unless Commit() succeeded.
  class Txn {
   public:
    explicit Txn(Impl* impl) : impl_(impl) {}
    Txn(const Txn&) = delete;
    Txn& operator=(const Txn&) = delete;
    ~Txn() {
      // Some errors (SQLITE_FULL, IOERR, NOMEM) roll back on their own.
      if (active_ && !sqlite3_get_autocommit(impl_->db)) {
        sqlite3_exec(impl_->db, "ROLLBACK", nullptr, nullptr, nullptr);
      }
    }
    Status Begin() {
      MUGSHOT_RETURN_IF_ERROR(impl_->Exec("BEGIN IMMEDIATE"));
      active_ = true;
      return OkStatus();
    }
    Status Commit() {
      MUGSHOT_RETURN_IF_ERROR(impl_->Exec("COMMIT"));
      active_ = false;
      return OkStatus();
    }

   private:
    Impl* impl_;
    bool active_ = false;
  };
};

Status Database::Impl::Configure() {
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, kBusyTimeoutMs);
  {
    // The first statement that reads the header: a file that is not a
    // database fails here with SQLITE_NOTADB, before we write anything.
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st, Prepare("PRAGMA journal_mode=WAL"));
    const int rc = st.Step();
    if (rc != SQLITE_ROW) return Error(rc, "enable WAL");
    const std::string mode = ColumnText(st.get(), 0);
    if (mode != "wal" && !(in_memory && mode == "memory")) {
      return FailedPreconditionError("cannot enable WAL on " + path +
                                     ": journal_mode is '" + mode + "'");
    }
  }
  if (sqlite3_db_readonly(db, "main") == 1) {
    return FailedPreconditionError("database " + path +
                                   " could only be opened read-only");
  }
  MUGSHOT_RETURN_IF_ERROR(Exec("PRAGMA synchronous=FULL"));
  MUGSHOT_RETURN_IF_ERROR(Exec("PRAGMA foreign_keys=ON"));
  // A build without foreign-key support ignores the pragma silently; ON
  // DELETE CASCADE would then leave orphaned views behind.
  MUGSHOT_ASSIGN_OR_RETURN(int64_t fk, QueryInt("PRAGMA foreign_keys"));
  if (fk != 1) return InternalError("SQLite foreign keys are unavailable");
  return OkStatus();
}

Status Database::Impl::Migrate() {
  auto check_version = [this](int64_t version) -> Status {
    if (version > kSchemaVersion) {
      return FailedPreconditionError(
          "database " + path + " has schema version " +
          std::to_string(version) + ", newer than this build knows (" +
          std::to_string(kSchemaVersion) + "); upgrade mugshot");
    }
    return OkStatus();
  };
  auto check_owner = [this](int64_t version) -> Status {
    MUGSHOT_ASSIGN_OR_RETURN(int64_t app_id, QueryInt("PRAGMA application_id"));
    if (app_id != 0 && app_id != kApplicationId) {
      return FailedPreconditionError(path + " is not a mugshot database");
    }
    if (version == 0) {
      MUGSHOT_ASSIGN_OR_RETURN(int64_t tables,
                               QueryInt("SELECT COUNT(*) FROM sqlite_schema"));
      if (tables != 0) {
        return FailedPreconditionError(
            path + " is an SQLite database of another program");
      }
    }
    return OkStatus();
  };

  MUGSHOT_ASSIGN_OR_RETURN(int64_t version, QueryInt("PRAGMA user_version"));
  MUGSHOT_RETURN_IF_ERROR(check_version(version));
  MUGSHOT_RETURN_IF_ERROR(check_owner(version));
  if (version == kSchemaVersion) return OkStatus();

  Txn txn(this);
  MUGSHOT_RETURN_IF_ERROR(txn.Begin());
  // Another process may have migrated between our read and the write lock.
  MUGSHOT_ASSIGN_OR_RETURN(version, QueryInt("PRAGMA user_version"));
  MUGSHOT_RETURN_IF_ERROR(check_version(version));
  MUGSHOT_RETURN_IF_ERROR(check_owner(version));
  for (int64_t step = version; step < kSchemaVersion; ++step) {
    MUGSHOT_RETURN_IF_ERROR(Exec(kMigrations[step]));
  }
  // Pragmas take no bound parameters; both values are our own integers.
  const std::string bump =
      "PRAGMA user_version=" + std::to_string(kSchemaVersion) +
      "; PRAGMA application_id=" + std::to_string(kApplicationId) + ";";
  MUGSHOT_RETURN_IF_ERROR(Exec(bump.c_str()));
  return txn.Commit();
}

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

StatusOr<AddResult> Database::AddView(const StoredView& view) {
  MUGSHOT_RETURN_IF_ERROR(ValidateView(view));
  std::lock_guard<std::mutex> lock(impl_->mu);
  Impl::Txn txn(impl_.get());
  MUGSHOT_RETURN_IF_ERROR(txn.Begin());
  MUGSHOT_ASSIGN_OR_RETURN(AddResult result, impl_->InsertView(view, 0));
  if (result.created) {
    MUGSHOT_RETURN_IF_ERROR(
        impl_->LogChange(0, "add_view", result.view_id, view.object));
  }
  MUGSHOT_RETURN_IF_ERROR(txn.Commit());
  return result;
}

// Validate-first rather than a SAVEPOINT per view: everything AddView can
// refuse for a view's own sake (ValidateView, metadata that is not UTF-8) is
// decided without SQL, so no statement of the transaction can fail because
// of one view's content. What can still fail inside (busy, disk full, I/O)
// is the connection's problem, and SQLite may already have rolled the whole
// transaction back for it, so the batch fails as a whole.
StatusOr<std::vector<StatusOr<AddResult>>> Database::AddViews(
    const std::vector<StoredView>& views) {
  std::vector<StatusOr<AddResult>> results;
  results.reserve(views.size());
  bool any_valid = false;
  for (const StoredView& view : views) {
    Status s = ValidateView(view);
    if (s.ok()) s = MetadataToJson(view.metadata).status();
    if (s.ok()) {
      results.emplace_back(AddResult{});
      any_valid = true;
    } else {
      results.emplace_back(std::move(s));
    }
  }
  if (!any_valid) return results;
  std::lock_guard<std::mutex> lock(impl_->mu);
  Impl::Txn txn(impl_.get());
  MUGSHOT_RETURN_IF_ERROR(txn.Begin());
  for (size_t i = 0; i < views.size(); ++i) {
    if (!results[i].ok()) continue;
    // A repeat inside the batch sees the earlier insert (same transaction),
    // so it is a duplicate exactly as with one AddView after the other.
    MUGSHOT_ASSIGN_OR_RETURN(AddResult result, impl_->InsertView(views[i], 0));
    if (result.created) {
      MUGSHOT_RETURN_IF_ERROR(
          impl_->LogChange(0, "add_view", result.view_id, views[i].object));
    }
    results[i] = result;
  }
  MUGSHOT_RETURN_IF_ERROR(txn.Commit());
  return results;
}

Status Database::Impl::LogChange(int64_t seq, const char* kind, int64_t view_id,
                                 const std::string& object) {
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st, Prepare("INSERT INTO changes(seq, kind, view_id, object, "
                       "created_ms) VALUES(?1, ?2, ?3, ?4, ?5)"));
  if (seq > 0) st.Int(1, seq);  // unbound stays NULL: SQLite picks the seq
  st.Text(2, kind);
  st.Int(3, view_id);
  st.Text(4, object);
  st.Int(5, NowUnixMs());
  const int rc = st.Step();
  if (rc != SQLITE_DONE) return Error(rc, "log change");
  return OkStatus();
}

StatusOr<AddResult> Database::Impl::InsertView(const StoredView& view,
                                               int64_t id) {
  MUGSHOT_ASSIGN_OR_RETURN(std::string metadata, MetadataToJson(view.metadata));
  const std::string content_hash =
      view.content_hash.empty() ? DeriveContentHash(view) : view.content_hash;
  const int64_t created_ms =
      view.created_unix_ms > 0 ? view.created_unix_ms : NowUnixMs();
  const std::string vfh = EncodeFloats(view.descriptor.vfh);
  const std::string color = EncodeFloats(view.descriptor.color);
  const std::string plane = EncodeFloats(view.plane);

  int64_t object_id = 0;
  {
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st, Prepare("INSERT INTO objects(name, created_ms) VALUES(?1, ?2) "
                         "ON CONFLICT(name) DO NOTHING"));
    st.Text(1, view.object);
    st.Int(2, created_ms);
    const int rc = st.Step();
    if (rc != SQLITE_DONE) return Error(rc, "insert object");
  }
  {
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st,
                             Prepare("SELECT id FROM objects WHERE name = ?1"));
    st.Text(1, view.object);
    const int rc = st.Step();
    if (rc != SQLITE_ROW) return Error(rc, "find object");
    object_id = sqlite3_column_int64(st.get(), 0);
  }
  AddResult result;
  {
    // With an explicit id there is no ON CONFLICT clause: a replica must
    // store exactly the writer's view or fail loudly.
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st,
        Prepare(id > 0
                    ? "INSERT INTO views(object_id, content_hash, vfh, color, "
                      "height_m, major_m, minor_m, plane_known, range_m, "
                      "num_points, cluster, cluster_points, cluster_quantum_m, "
                      "plane, metadata, created_ms, id) VALUES(?1, ?2, ?3, ?4, "
                      "?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, "
                      "?17)"
                    : "INSERT INTO views(object_id, content_hash, vfh, color, "
                      "height_m, major_m, minor_m, plane_known, range_m, "
                      "num_points, cluster, cluster_points, cluster_quantum_m, "
                      "plane, metadata, created_ms) VALUES(?1, ?2, ?3, ?4, ?5, "
                      "?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16) ON "
                      "CONFLICT(object_id, content_hash) DO NOTHING"));
    const ViewDescriptor& d = view.descriptor;
    st.Int(1, object_id);
    st.Text(2, content_hash);
    st.Blob(3, vfh);
    st.Blob(4, color);
    st.Real(5, d.geometry.height_m);
    st.Real(6, d.geometry.major_m);
    st.Real(7, d.geometry.minor_m);
    st.Int(8, d.geometry.plane_known ? 1 : 0);
    st.Real(9, d.range_m);
    st.Int(10, d.num_points);
    st.Blob(11, view.cluster_blob);
    st.Int(12, view.cluster_points);
    st.Real(13, view.cluster_quantum_m);
    st.Blob(14, plane);
    st.Text(15, metadata);
    st.Int(16, created_ms);
    if (id > 0) st.Int(17, id);
    const int rc = st.Step();
    if (id > 0 && (rc & 0xFF) == SQLITE_CONSTRAINT) {
      return FailedPreconditionError(
          "replicated view " + std::to_string(id) + " of '" + view.object +
          "' conflicts with a view already stored in " + path +
          ": this database has diverged from the writer's");
    }
    if (rc != SQLITE_DONE) return Error(rc, "insert view");
    result.created = sqlite3_changes(db) > 0;
    if (result.created) result.view_id = sqlite3_last_insert_rowid(db);
  }
  if (!result.created) {
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st, Prepare("SELECT id FROM views WHERE object_id = ?1 "
                         "AND content_hash = ?2"));
    st.Int(1, object_id);
    st.Text(2, content_hash);
    const int rc = st.Step();
    if (rc != SQLITE_ROW) return Error(rc, "find existing view");
    result.view_id = sqlite3_column_int64(st.get(), 0);
  }
  return result;
}

Status Database::UpdateDescriptor(int64_t view_id,
                                  const ViewDescriptor& descriptor) {
  MUGSHOT_RETURN_IF_ERROR(ValidateDescriptor(descriptor));
  const std::string vfh = EncodeFloats(descriptor.vfh);
  const std::string color = EncodeFloats(descriptor.color);
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st,
      impl_->Prepare("UPDATE views SET vfh = ?2, color = ?3, height_m = ?4, "
                     "major_m = ?5, minor_m = ?6, plane_known = ?7, "
                     "range_m = ?8, num_points = ?9 WHERE id = ?1"));
  st.Int(1, view_id);
  st.Blob(2, vfh);
  st.Blob(3, color);
  st.Real(4, descriptor.geometry.height_m);
  st.Real(5, descriptor.geometry.major_m);
  st.Real(6, descriptor.geometry.minor_m);
  st.Int(7, descriptor.geometry.plane_known ? 1 : 0);
  st.Real(8, descriptor.range_m);
  st.Int(9, descriptor.num_points);
  const int rc = st.Step();
  if (rc != SQLITE_DONE) return impl_->Error(rc, "update descriptor");
  if (sqlite3_changes(impl_->db) == 0) {
    return NotFoundError("view " + std::to_string(view_id) + " not found");
  }
  return OkStatus();
}

StatusOr<int64_t> Database::DeleteObject(const std::string& name) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  Impl::Txn txn(impl_.get());
  MUGSHOT_RETURN_IF_ERROR(txn.Begin());
  int64_t object_id = 0;
  int64_t views = 0;
  {
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st,
        impl_->Prepare("SELECT o.id, (SELECT COUNT(*) FROM views v WHERE "
                       "v.object_id = o.id) FROM objects o WHERE o.name = ?1"));
    st.Text(1, name);
    const int rc = st.Step();
    if (rc == SQLITE_DONE) {
      return NotFoundError("object '" + name + "' not found");
    }
    if (rc != SQLITE_ROW) return impl_->Error(rc, "find object");
    object_id = sqlite3_column_int64(st.get(), 0);
    views = sqlite3_column_int64(st.get(), 1);
  }
  {
    // One delete_view per view, so that replicas apply a single kind of
    // delete. Collected first: the cached statement must finish before
    // LogChange prepares another.
    std::vector<int64_t> view_ids;
    {
      MUGSHOT_ASSIGN_OR_RETURN(
          Stmt st, impl_->Prepare("SELECT id FROM views WHERE object_id = ?1 "
                                  "ORDER BY id"));
      st.Int(1, object_id);
      for (;;) {
        const int rc = st.Step();
        if (rc == SQLITE_DONE) break;
        if (rc != SQLITE_ROW) return impl_->Error(rc, "list object views");
        view_ids.push_back(sqlite3_column_int64(st.get(), 0));
      }
    }
    for (int64_t id : view_ids) {
      MUGSHOT_RETURN_IF_ERROR(impl_->LogChange(0, "delete_view", id, name));
    }
  }
  {
    // Views go with it through ON DELETE CASCADE.
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st, impl_->Prepare("DELETE FROM objects WHERE id = ?1"));
    st.Int(1, object_id);
    const int rc = st.Step();
    if (rc != SQLITE_DONE) return impl_->Error(rc, "delete object");
  }
  MUGSHOT_RETURN_IF_ERROR(txn.Commit());
  return views;
}

Status Database::DeleteView(int64_t view_id) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  Impl::Txn txn(impl_.get());
  MUGSHOT_RETURN_IF_ERROR(txn.Begin());
  int64_t object_id = 0;
  std::string object;
  {
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st, impl_->Prepare("SELECT v.object_id, o.name FROM views v JOIN "
                                "objects o ON o.id = v.object_id WHERE "
                                "v.id = ?1"));
    st.Int(1, view_id);
    const int rc = st.Step();
    if (rc == SQLITE_DONE) {
      return NotFoundError("view " + std::to_string(view_id) + " not found");
    }
    if (rc != SQLITE_ROW) return impl_->Error(rc, "find view");
    object_id = sqlite3_column_int64(st.get(), 0);
    object = ColumnText(st.get(), 1);
  }
  MUGSHOT_RETURN_IF_ERROR(impl_->LogChange(0, "delete_view", view_id, object));
  MUGSHOT_RETURN_IF_ERROR(impl_->RemoveView(object_id, view_id));
  return txn.Commit();
}

Status Database::Impl::RemoveView(int64_t object_id, int64_t view_id) {
  {
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st,
                             Prepare("DELETE FROM views WHERE id = ?1"));
    st.Int(1, view_id);
    const int rc = st.Step();
    if (rc != SQLITE_DONE) return Error(rc, "delete view");
  }
  {
    // An object exists only while it has views (AddView creates it), so the
    // last view takes the object with it.
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st, Prepare("DELETE FROM objects WHERE id = ?1 AND NOT "
                         "EXISTS (SELECT 1 FROM views WHERE "
                         "object_id = ?1)"));
    st.Int(1, object_id);
    const int rc = st.Step();
    if (rc != SQLITE_DONE) return Error(rc, "delete empty object");
  }
  return OkStatus();
}

StatusOr<std::vector<ObjectSummary>> Database::ListObjects() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st,
      impl_->Prepare("SELECT o.name, COUNT(v.id), "
                     "AVG(v.height_m), AVG(v.major_m), AVG(v.minor_m), "
                     "MIN(v.height_m), MIN(v.major_m), MIN(v.minor_m), "
                     "MAX(v.height_m), MAX(v.major_m), MAX(v.minor_m), "
                     "MIN(v.plane_known), MAX(v.plane_known), o.created_ms "
                     "FROM objects o LEFT JOIN views v ON v.object_id = o.id "
                     "GROUP BY o.id ORDER BY o.name"));
  std::vector<ObjectSummary> out;
  auto f = [&st](int col) {
    return static_cast<float>(sqlite3_column_double(st.get(), col));
  };
  for (;;) {
    const int rc = st.Step();
    if (rc == SQLITE_DONE) break;
    if (rc != SQLITE_ROW) return impl_->Error(rc, "list objects");
    ObjectSummary s;
    s.name = ColumnText(st.get(), 0);
    s.view_count = sqlite3_column_int64(st.get(), 1);
    s.mean = {f(2), f(3), f(4), false};
    s.min = {f(5), f(6), f(7), false};
    s.max = {f(8), f(9), f(10), false};
    const bool all_known = sqlite3_column_int64(st.get(), 11) != 0;
    const bool any_known = sqlite3_column_int64(st.get(), 12) != 0;
    s.mean.plane_known = all_known;
    s.min.plane_known = all_known;
    s.max.plane_known = any_known;
    s.created_unix_ms = sqlite3_column_int64(st.get(), 13);
    out.push_back(std::move(s));
  }
  return out;
}

Status Database::ForEachView(bool with_blobs,
                             const std::function<void(StoredView&&)>& fn) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st,
      impl_->Prepare(with_blobs ? kSelectAllWithBlob : kSelectAllNoBlob));
  for (;;) {
    const int rc = st.Step();
    if (rc == SQLITE_DONE) return OkStatus();
    if (rc != SQLITE_ROW) return impl_->Error(rc, "read views");
    MUGSHOT_ASSIGN_OR_RETURN(StoredView view, RowToView(st.get()));
    fn(std::move(view));
  }
}

StatusOr<std::optional<StoredView>> Database::GetView(int64_t view_id,
                                                      bool with_blob) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  MUGSHOT_ASSIGN_OR_RETURN(
      Stmt st,
      impl_->Prepare(with_blob ? kSelectOneWithBlob : kSelectOneNoBlob));
  st.Int(1, view_id);
  const int rc = st.Step();
  if (rc == SQLITE_DONE) return std::optional<StoredView>();
  if (rc != SQLITE_ROW) return impl_->Error(rc, "read view");
  MUGSHOT_ASSIGN_OR_RETURN(StoredView view, RowToView(st.get()));
  return std::optional<StoredView>(std::move(view));
}

StatusOr<std::vector<Change>> Database::ChangesSince(int64_t after_seq,
                                                     int limit) {
  if (limit < 1) return InvalidArgumentError("limit must be >= 1");
  std::lock_guard<std::mutex> lock(impl_->mu);
  // One read transaction, so the log and the views it names are one
  // snapshot even when another process writes the file meanwhile.
  MUGSHOT_RETURN_IF_ERROR(impl_->Exec("BEGIN"));
  struct EndRead {
    Impl* impl;
    ~EndRead() { sqlite3_exec(impl->db, "COMMIT", nullptr, nullptr, nullptr); }
  } end_read{impl_.get()};
  std::vector<Change> out;
  {
    MUGSHOT_ASSIGN_OR_RETURN(
        Stmt st,
        impl_->Prepare("SELECT seq, kind, view_id, object FROM changes "
                       "WHERE seq > ?1 ORDER BY seq LIMIT ?2"));
    st.Int(1, after_seq);
    st.Int(2, limit);
    for (;;) {
      const int rc = st.Step();
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW) return impl_->Error(rc, "read changes");
      Change c;
      c.seq = sqlite3_column_int64(st.get(), 0);
      const std::string kind = ColumnText(st.get(), 1);
      if (kind == "add_view") {
        c.kind = Change::Kind::kAddView;
      } else if (kind == "delete_view") {
        c.kind = Change::Kind::kDeleteView;
      } else {
        return DataLossError("change " + std::to_string(c.seq) +
                             " has unknown kind '" + kind + "'");
      }
      c.view_id = sqlite3_column_int64(st.get(), 2);
      c.object = ColumnText(st.get(), 3);
      out.push_back(std::move(c));
    }
  }
  for (Change& c : out) {
    if (c.kind != Change::Kind::kAddView) continue;
    MUGSHOT_ASSIGN_OR_RETURN(Stmt st, impl_->Prepare(kSelectOneWithBlob));
    st.Int(1, c.view_id);
    const int rc = st.Step();
    if (rc == SQLITE_DONE) continue;  // deleted since; its delete follows
    if (rc != SQLITE_ROW) return impl_->Error(rc, "read changed view");
    MUGSHOT_ASSIGN_OR_RETURN(StoredView view, RowToView(st.get()));
    c.view = std::move(view);
  }
  return out;
}

StatusOr<int64_t> Database::LatestSeq() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->QueryInt("SELECT COALESCE(MAX(seq), 0) FROM changes");
}

StatusOr<bool> Database::ApplyChange(const Change& change) {
  if (change.seq <= 0) return InvalidArgumentError("change seq must be > 0");
  if (change.view_id <= 0) {
    return InvalidArgumentError("change view_id must be > 0");
  }
  const bool add_view =
      change.kind == Change::Kind::kAddView && change.view.has_value();
  if (add_view) {
    MUGSHOT_RETURN_IF_ERROR(ValidateView(*change.view));
    if (change.view->id != change.view_id ||
        change.view->object != change.object) {
      return InvalidArgumentError("change " + std::to_string(change.seq) +
                                  ": view does not match view_id/object");
    }
  }
  std::lock_guard<std::mutex> lock(impl_->mu);
  Impl::Txn txn(impl_.get());
  MUGSHOT_RETURN_IF_ERROR(txn.Begin());
  MUGSHOT_ASSIGN_OR_RETURN(
      int64_t latest,
      impl_->QueryInt("SELECT COALESCE(MAX(seq), 0) FROM changes"));
  if (change.seq <= latest) return false;  // already applied
  if (add_view) {
    MUGSHOT_RETURN_IF_ERROR(
        impl_->InsertView(*change.view, change.view_id).status());
  } else if (change.kind == Change::Kind::kDeleteView) {
    int64_t object_id = 0;  // 0: not here (e.g. its add was skipped)
    {
      MUGSHOT_ASSIGN_OR_RETURN(
          Stmt st, impl_->Prepare("SELECT object_id FROM views WHERE id = ?1"));
      st.Int(1, change.view_id);
      const int rc = st.Step();
      if (rc == SQLITE_ROW) {
        object_id = sqlite3_column_int64(st.get(), 0);
      } else if (rc != SQLITE_DONE) {
        return impl_->Error(rc, "find view");
      }
    }
    if (object_id != 0) {
      MUGSHOT_RETURN_IF_ERROR(impl_->RemoveView(object_id, change.view_id));
    }
  }
  MUGSHOT_RETURN_IF_ERROR(impl_->LogChange(
      change.seq,
      change.kind == Change::Kind::kAddView ? "add_view" : "delete_view",
      change.view_id, change.object));
  MUGSHOT_RETURN_IF_ERROR(txn.Commit());
  return true;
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

}  // namespace mugshot::db
