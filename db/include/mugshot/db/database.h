// The persistent model store: SQLite (WAL mode) holding objects, their views
// and the descriptor settings. No SQLite types leak out of this header.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mugshot/core/descriptor.h"
#include "mugshot/core/status.h"

namespace mugshot::db {

// One stored training view.
// cluster_blob: the packed cluster (mugshot::wire) the descriptors were
// computed from, so they can be recomputed when settings change.
// plane: the supporting plane of the cluster, 4 coefficients (a, b, c, d) of
//   a x + b y + c z + d = 0 in metres, or empty if unknown.
// content_hash: identifies the content; (object, content_hash) is unique.
//   Left empty, AddView derives one from cluster_blob, vfh and color.
// object: opaque bytes to the store (stored and compared byte for byte);
//   validating UTF-8 and length is the service's job.
// created_unix_ms: 0 on AddView means "now".
// descriptor must pass ValidateDescriptor (descriptor.h), the classifier's
// rules too, so that every stored view can be indexed; the other floats must
// be finite. The store refuses anything else with kInvalidArgument before it
// writes.
struct StoredView {
  int64_t id = 0;
  std::string object;
  ViewDescriptor descriptor;
  std::string cluster_blob;
  uint32_t cluster_points = 0;
  float cluster_quantum_m = 0.001f;
  std::vector<float> plane;
  std::string content_hash;
  std::map<std::string, std::string> metadata;
  int64_t created_unix_ms = 0;
};

// Geometry aggregates over the object's views, per component (so min.major_m
// and min.minor_m may come from different views). plane_known: mean and min
// are true when every view knew its plane, max when any view did.
struct ObjectSummary {
  std::string name;
  int64_t view_count = 0;
  Geometry mean, min, max;
  int64_t created_unix_ms = 0;
};

struct AddResult {
  int64_t view_id = 0;
  bool created = false;  // false: (object, content_hash) was already stored
};

// One entry of the change log (the `changes` table), which read replicas
// follow. Every view insert and delete writes one entry in the same
// transaction; DeleteObject writes one kDeleteView per view it deletes (so a
// replica only ever applies two kinds of change). seq grows strictly and is
// never reused. view: for a kAddView read by ChangesSince, the full view
// (with its cluster blob) when it still exists; nullopt when it was deleted
// since (a later kDeleteView follows, so the add may be skipped).
struct Change {
  enum class Kind { kAddView, kDeleteView };
  int64_t seq = 0;
  Kind kind = Kind::kAddView;
  int64_t view_id = 0;
  std::string object;
  std::optional<StoredView> view;
};

// A cache entry kept beside the views, e.g. mugshotd's prepared-models
// snapshot: data derived from the views, and the key (chosen by the caller)
// of what it was derived from. The store drops every entry in the same
// transaction as any insert, change or delete of a view (SQL triggers, so
// also for other programs writing the file): an entry that is present was
// put after the last change to the views.
struct DerivedEntry {
  std::string key;
  std::string data;  // opaque bytes
};

// Ownership: owns one SQLite connection, closed by the destructor.
// Thread-safety: all methods are thread-safe (calls are serialised on an
// internal mutex; one connection, so calls do not run in parallel). Several
// processes may open the same file; SQLite's locks plus a 5 s busy timeout
// arbitrate, then kUnavailable.
// Durability: each write is its own transaction and is durable
// (synchronous=FULL in WAL mode) when the method returns OK; AddViews makes
// a whole batch one transaction (one fsync).
// Errors: kInvalidArgument for bad arguments (empty name, a descriptor that
// ValidateDescriptor refuses, NaN), kNotFound for missing objects/views,
// kUnavailable when SQLite is busy, kDataLoss when the file or a stored row
// is corrupt (a row whose blobs have impossible lengths names the view id),
// kInternal otherwise.
class Database {
 public:
  // Opens or creates the file, enables WAL and applies schema migrations
  // (kept in code, recorded in PRAGMA user_version). ":memory:" is allowed.
  // A file written by a newer schema, or another program's SQLite file, is
  // kFailedPrecondition; a file that is not SQLite at all is kDataLoss; a path
  // in a missing directory is kInvalidArgument.
  static StatusOr<std::unique_ptr<Database>> Open(const std::string& path);
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  StatusOr<std::optional<std::string>> GetSetting(const std::string& key);
  Status PutSetting(const std::string& key, const std::string& value);

  // Derived data (see DerivedEntry): nullopt when absent, which it is after
  // any change to the views since it was put.
  StatusOr<std::optional<DerivedEntry>> GetDerived(const std::string& name);
  // Stores or replaces the named entry. kInvalidArgument for an empty name.
  Status PutDerived(const std::string& name, const std::string& key,
                    const std::string& data);

  // Creates the object on first use. The view is stored once per
  // (object, content_hash); a repeat returns the existing id, created=false.
  StatusOr<AddResult> AddView(const StoredView& view);
  // Group commit: stores the views in ONE transaction (one WAL fsync), with
  // exactly the semantics of calling AddView on each in order - the same
  // ids, created flags and change-log entries, a repeat of an earlier view
  // of the same batch (or of a stored one) is created=false with that id.
  // Every view is validated before the transaction starts: an invalid view
  // (what AddView would refuse with kInvalidArgument) gets its own error in
  // the result and is skipped, and the others are still stored. A storage
  // error (busy, disk full, I/O) rolls the whole batch back and is the
  // outer Status: then nothing of the batch is stored. The result has one
  // entry per input view, in input order. An empty batch (or one where
  // every view is invalid) does not touch the file.
  StatusOr<std::vector<StatusOr<AddResult>>> AddViews(
      const std::vector<StoredView>& views);
  // Replaces the descriptors of an existing view (used by reindexing).
  Status UpdateDescriptor(int64_t view_id, const ViewDescriptor& descriptor);

  // Deletes the object and all its views; returns how many views went.
  StatusOr<int64_t> DeleteObject(const std::string& name);
  // Deleting an object's last view deletes the object too.
  Status DeleteView(int64_t view_id);

  StatusOr<std::vector<ObjectSummary>> ListObjects();
  // Calls fn for every view in id order. with_blobs=false skips the cluster
  // blob (cheaper for loading the index at startup). fn runs with the
  // internal lock held: it must not call back into this Database (deadlock).
  // A corrupt row stops the walk with kDataLoss (earlier views were
  // delivered).
  Status ForEachView(bool with_blobs,
                     const std::function<void(StoredView&&)>& fn);
  // nullopt when there is no such view.
  StatusOr<std::optional<StoredView>> GetView(int64_t view_id, bool with_blob);

  // Replication (see Change). Up to `limit` (>= 1) changes with
  // seq > after_seq, in seq order.
  StatusOr<std::vector<Change>> ChangesSince(int64_t after_seq, int limit);
  // The highest seq in the change log; 0 when it is empty.
  StatusOr<int64_t> LatestSeq();
  // Replica side: applies a change read from a writer's ChangesSince, keeping
  // the writer's seq and view id, in one transaction with its log entry.
  // Returns false (and changes nothing) when change.seq <= LatestSeq(), so
  // re-applying is a no-op. An add without a view, or a delete of a view that
  // is not here, only records the seq. kFailedPrecondition when the view id
  // or (object, content_hash) is already taken by another view (the replica
  // has diverged from the writer).
  StatusOr<bool> ApplyChange(const Change& change);

  StatusOr<int64_t> ViewCount();
  StatusOr<int64_t> ObjectCount();
  // Bytes of the database file plus its WAL.
  int64_t SizeBytes() const;
  const std::string& path() const;
  // OK when PRAGMA integrity_check says "ok" and foreign_key_check finds
  // nothing; kDataLoss listing the first problems otherwise.
  Status IntegrityCheck();

  // What the connection's writes survive, as SQLite reports it (not as it
  // was asked): journal_mode "wal" ("memory" for ":memory:") and
  // synchronous 2 (FULL: a write that returned OK is on disk, power loss
  // included) on every file this class opens.
  struct Durability {
    std::string journal_mode;
    int synchronous = 0;  // 0 OFF, 1 NORMAL, 2 FULL, 3 EXTRA
  };
  StatusOr<Durability> GetDurability();

 private:
  struct Impl;
  explicit Database(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mugshot::db
