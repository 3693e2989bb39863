// The views and objects of the store: adding (one view, or a batch in one
// transaction), reindexing, deleting, listing and reading them. Each write
// logs its change (change_log.cc) in its own transaction.
#include <sqlite3.h>

#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "database_impl.h"
#include "mugshot/core/descriptor.h"
#include "mugshot/core/status.h"
#include "mugshot/db/database.h"
#include "statement.h"
#include "view_rows.h"

namespace mugshot::db {

using internal::ColumnText;
using internal::EncodeFloats;
using internal::kSelectAllNoBlob;
using internal::kSelectAllWithBlob;
using internal::kSelectOneNoBlob;
using internal::kSelectOneWithBlob;
using internal::NowUnixMs;
using internal::RowToView;
using internal::Stmt;
using internal::ValidateView;

namespace {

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

}  // namespace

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

}  // namespace mugshot::db
