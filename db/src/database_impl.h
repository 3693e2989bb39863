// Database::Impl: the store's one SQLite connection with its statement
// cache, error mapping and write transactions. Defined here so that the
// files of mugshot::db (schema.cc, view_store.cc, change_log.cc,
// database.cc) share it; internal, never included by users of database.h.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <mutex>
#include <string>
#include <unordered_map>

#include "mugshot/core/status.h"
#include "mugshot/db/database.h"
#include "statement.h"

namespace mugshot::db {

// Ownership: owns the connection and its cached statements; the destructor
// finalizes them and closes it. Thread-safety: none of its own; every user
// holds mu (Database's public calls take it for their whole run).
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
  StatusOr<internal::Stmt> Prepare(const char* sql) {
    auto it = cache.find(sql);
    if (it != cache.end()) return internal::Stmt(it->second);
    sqlite3_stmt* stmt = nullptr;
    const int rc = sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT,
                                      &stmt, nullptr);
    if (rc != SQLITE_OK) return Error(rc, "prepare");
    cache.emplace(sql, stmt);
    return internal::Stmt(stmt);
  }

  // Constant SQL only (no caller data).
  Status Exec(const char* sql) {
    const int rc = sqlite3_exec(db, sql, nullptr, nullptr, nullptr);
    if (rc != SQLITE_OK) return Error(rc, std::string("exec '") + sql + "'");
    return OkStatus();
  }

  // Runs a query that yields one integer (pragmas, counts).
  StatusOr<int64_t> QueryInt(const char* sql) {
    MUGSHOT_ASSIGN_OR_RETURN(internal::Stmt st, Prepare(sql));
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

}  // namespace mugshot::db
