// The change log read replicas follow: appending to it (LogChange, from
// every view write), reading it with the views it names (ChangesSince), and
// applying a writer's change on a replica (ApplyChange).
#include <sqlite3.h>

#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "database_impl.h"
#include "mugshot/core/status.h"
#include "mugshot/db/database.h"
#include "statement.h"
#include "view_rows.h"

namespace mugshot::db {

using internal::ColumnText;
using internal::kSelectOneWithBlob;
using internal::NowUnixMs;
using internal::RowToView;
using internal::Stmt;
using internal::ValidateView;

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

}  // namespace mugshot::db
