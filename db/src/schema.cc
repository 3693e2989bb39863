// Opening the connection's file as a mugshot store: its pragmas
// (Database::Impl::Configure) and the ordered schema migrations
// (Database::Impl::Migrate, recorded in PRAGMA user_version).
#include <sqlite3.h>

#include <cstdint>
#include <string>

#include "database_impl.h"
#include "mugshot/core/status.h"
#include "statement.h"

namespace mugshot::db {

using internal::ColumnText;
using internal::Stmt;

namespace {

constexpr int kBusyTimeoutMs = 5000;
// PRAGMA application_id marks the file as ours ("MUGS"), so we refuse to add
// our tables to some other program's SQLite database.
constexpr int32_t kApplicationId = 0x4D554753;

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

}  // namespace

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

}  // namespace mugshot::db
