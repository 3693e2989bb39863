// mugshotd's start-up on the model database: the descriptor settings check
// and reindex, the two-thread load of every view, the preparation of the
// models, and the prepared-models snapshot read at start and written at
// start and shutdown.
#include "startup.h"

#include <spdlog/spdlog.h>

#include <Eigen/Core>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <new>
#include <optional>
#include <string>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#include "convert.h"
#include "mugshot/wire/codec.h"
#include "text.h"

namespace mugshot::server {
namespace {

struct Blob {
  int64_t id = 0;
  std::string object;
  std::string blob;
  uint32_t points = 0;
  float quantum_m = 0.001f;
  std::vector<float> plane;
};

Status Reindex(db::Database& db, const DescriptorOptions& options,
               std::size_t* count) {
  // Collect first: ForEachView holds the database lock during the callback,
  // and UpdateDescriptor needs it.
  std::vector<Blob> blobs;
  MUGSHOT_RETURN_IF_ERROR(db.ForEachView(true, [&](db::StoredView&& v) {
    blobs.push_back({v.id, std::move(v.object), std::move(v.cluster_blob),
                     v.cluster_points, v.cluster_quantum_m,
                     std::move(v.plane)});
  }));
  for (const Blob& b : blobs) {
    auto pts = wire::DecodeCluster(b.blob, b.points, b.quantum_m);
    if (!pts.ok()) {
      return DataLossError("reindex: view " + std::to_string(b.id) +
                           " has an unreadable cluster blob: " +
                           pts.status().message());
    }
    std::optional<Eigen::Vector4f> plane;
    if (b.plane.size() == 4) {
      plane = Eigen::Vector4f(b.plane[0], b.plane[1], b.plane[2], b.plane[3]);
    }
    Cloud::Ptr cloud = CloudFromPoints(*pts);
    auto desc = ComputeDescriptors(*cloud, plane, options);
    if (!desc.ok()) {
      return Status(desc.status().code(),
                    "reindex: view " + std::to_string(b.id) + " of '" +
                        b.object + "': " + desc.status().message());
    }
    MUGSHOT_RETURN_IF_ERROR(db.UpdateDescriptor(b.id, *desc));
    ++*count;
    if (*count % 100 == 0) {
      spdlog::info("reindex: {}/{} views", *count, blobs.size());
    }
  }
  return OkStatus();
}

// The views LoadModels left out, each by id, object and reason (the first
// kListed of them), so that the operator can delete or reindex them.
void LogSkipped(const db::Database& db, const LoadReport& load) {
  if (load.skipped.empty()) return;
  constexpr std::size_t kListed = 20;
  spdlog::error(
      "database {}: {} stored views cannot be indexed by this version and "
      "are NOT served; delete each with `mugshot delete-view ID` (and "
      "re-add it under a valid name), or run mugshotd --reindex if its "
      "descriptors are stale:",
      db.path(), load.skipped.size());
  for (std::size_t i = 0; i < load.skipped.size() && i < kListed; ++i) {
    const auto& v = load.skipped[i];
    spdlog::error("  view {} of \"{}\": {}", v.id, Printable(v.object),
                  v.reason.message());
  }
  if (load.skipped.size() > kListed) {
    spdlog::error("  ... and {} more", load.skipped.size() - kListed);
  }
}

}  // namespace

Status CheckDescriptorSettings(db::Database& db,
                               const DescriptorOptions& options, bool reindex,
                               std::size_t* reindexed) {
  *reindexed = 0;
  const std::string want = options.Fingerprint();
  MUGSHOT_ASSIGN_OR_RETURN(std::optional<std::string> stored,
                           db.GetSetting(kDescriptorSettingsKey));
  if (!stored.has_value() && !reindex) {
    MUGSHOT_ASSIGN_OR_RETURN(int64_t views, db.ViewCount());
    if (views > 0) {
      // Views without a recorded fingerprint cannot be trusted to match.
      return FailedPreconditionError(
          "the database holds " + std::to_string(views) +
          " views but no descriptor settings; restart with --reindex");
    }
    return db.PutSetting(kDescriptorSettingsKey, want);
  }
  if (stored.has_value() && *stored == want && !reindex) return OkStatus();
  if (!reindex) {
    return FailedPreconditionError(
        "descriptor settings differ from the database's: stored " + *stored +
        ", this server " + want +
        "; restart with --reindex to recompute every view");
  }
  MUGSHOT_RETURN_IF_ERROR(Reindex(db, options, reindexed));
  return db.PutSetting(kDescriptorSettingsKey, want);
}

Status LoadModels(db::Database& db, ModelSet& models, LoadReport* report) {
  *report = LoadReport();
  // One allocation for the index's matrices instead of doubling (and
  // re-copying ~250 MB at 100k views) while they fill.
  auto count = db.ViewCount();
  if (count.ok() && *count > 0) {
    models.Reserve(static_cast<std::size_t>(*count));
  }
  // Two stages on two threads: a reader steps SQLite and parses the rows
  // (about half of a 100k-view load), this thread adds them to the models
  // (the other half, most of it first touches of the index's fresh memory).
  // Batches go through a short bounded queue, in database order, so the
  // models are filled exactly as a single thread would fill them.
  constexpr std::size_t kBatch = 512;
  constexpr std::size_t kQueued = 8;
  using Batch = std::vector<db::StoredView>;
  std::mutex mu;
  std::condition_variable changed;
  std::deque<Batch> queue;
  bool reader_done = false;
  // False when the reader runs on this thread (no thread to be had): then
  // nothing drains the queue while it reads, so it must not wait.
  bool bounded = true;
  std::atomic<bool> stop{false};
  Status read_status;
  auto push = [&](Batch&& b) {
    std::unique_lock lock(mu);
    changed.wait(lock, [&] {
      return !bounded || queue.size() < kQueued || stop.load();
    });
    if (stop.load()) return;
    queue.push_back(std::move(b));
    changed.notify_all();
  };
  auto read = [&] {
    Status s;
    try {
      Batch batch;
      batch.reserve(kBatch);
      s = db.ForEachView(false, [&](db::StoredView&& v) {
        // After a failed Add the rest is read and dropped: ForEachView
        // cannot be stopped from its callback.
        if (stop.load(std::memory_order_relaxed)) return;
        batch.push_back(std::move(v));
        if (batch.size() == kBatch) {
          push(std::move(batch));
          batch = Batch();
          batch.reserve(kBatch);
        }
      });
      if (!batch.empty()) push(std::move(batch));
    } catch (const std::bad_alloc&) {
      s = ResourceExhaustedError("out of memory while reading the views");
    } catch (const std::exception& e) {
      s = InternalError(std::string("reading the views failed: ") + e.what());
    }
    std::lock_guard lock(mu);
    read_status = std::move(s);
    reader_done = true;
    changed.notify_all();
  };
  std::optional<std::thread> reader;
  try {
    reader.emplace(read);
  } catch (const std::system_error&) {
    bounded = false;
    read();  // no thread to be had: read everything first, then add
  }
  // On every way out (an exception from Add included) the reader is told
  // to stop and joined.
  struct StopReader {
    std::optional<std::thread>& reader;
    std::mutex& mu;
    std::condition_variable& changed;
    std::atomic<bool>& stop;
    ~StopReader() {
      if (!reader || !reader->joinable()) return;
      {
        std::lock_guard lock(mu);
        stop.store(true);
      }
      changed.notify_all();
      reader->join();
    }
  } stop_reader{reader, mu, changed, stop};
  for (;;) {
    Batch batch;
    {
      std::unique_lock lock(mu);
      changed.wait(lock, [&] { return !queue.empty() || reader_done; });
      if (queue.empty()) break;
      batch = std::move(queue.front());
      queue.pop_front();
      changed.notify_all();
    }
    for (db::StoredView& v : batch) {
      const int64_t id = v.id;
      std::string object = v.object;
      Status s =
          models.Add({v.id, std::move(v.object), std::move(v.descriptor)});
      if (s.code() == StatusCode::kInvalidArgument) {
        // A row this version cannot index (a name it reserves, a descriptor
        // it refuses): the rest still serve.
        report->skipped.push_back({id, std::move(object), std::move(s)});
        continue;
      }
      if (!s.ok()) {
        return Status(s.code(), "loading view " + std::to_string(id) + ": " +
                                    s.message());
      }
      ++report->loaded;
    }
  }
  if (reader) reader->join();
  return read_status;
}

Status PrepareModels(const ModelSet& models, const ClassifyOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  MUGSHOT_RETURN_IF_ERROR(models.Prepare(options));
  const double ms = std::chrono::duration<double, std::milli>(
                        std::chrono::steady_clock::now() - t0)
                        .count();
  spdlog::info("models prepared for classification in {:.0f} ms ({} views)",
               ms, models.size());
  return OkStatus();
}

StatusOr<std::string> PreparedKey(db::Database& db,
                                  const DescriptorOptions& options) {
  MUGSHOT_ASSIGN_OR_RETURN(int64_t views, db.ViewCount());
  MUGSHOT_ASSIGN_OR_RETURN(int64_t seq, db.LatestSeq());
  return "views=" + std::to_string(views) + " seq=" + std::to_string(seq) +
         " descriptors=" + options.Fingerprint();
}

void RestorePrepared(db::Database& db, ModelSet& models,
                     const std::string& key) {
  const auto t0 = std::chrono::steady_clock::now();
  auto entry = db.GetDerived(kPreparedEntry);
  if (!entry.ok()) {
    spdlog::warn("prepared-models snapshot not read: {}",
                 entry.status().ToString());
    return;
  }
  if (!entry->has_value()) return;
  if ((*entry)->key != key) {
    spdlog::info(
        "prepared-models snapshot is stale ({}, the views: {}); "
        "recomputing",
        (*entry)->key, key);
    return;
  }
  Status s = models.LoadPrepared((*entry)->data);
  if (!s.ok()) {
    spdlog::warn("prepared-models snapshot not used: {}; recomputing",
                 s.ToString());
    return;
  }
  const double ms = std::chrono::duration<double, std::milli>(
                        std::chrono::steady_clock::now() - t0)
                        .count();
  spdlog::info("prepared-models snapshot restored in {:.0f} ms ({} bytes)", ms,
               (*entry)->data.size());
}

Status SavePrepared(db::Database& db, const ModelSet& models,
                    const std::string& key) {
  const std::string data = models.SavePrepared();
  Status s = db.PutDerived(kPreparedEntry, key, data);
  if (!s.ok()) {
    spdlog::warn("prepared-models snapshot not saved: {}", s.ToString());
    return s;
  }
  spdlog::info("prepared-models snapshot saved ({} bytes)", data.size());
  return OkStatus();
}

Status StartModels(db::Database& db, const DescriptorOptions& descriptors,
                   const ClassifyOptions& classify, bool reindex,
                   ModelSet& models, std::optional<std::string>* start_key) {
  *start_key = std::nullopt;
  std::size_t reindexed = 0;
  MUGSHOT_RETURN_IF_ERROR(
      CheckDescriptorSettings(db, descriptors, reindex, &reindexed));
  if (reindex) spdlog::info("reindexed {} views", reindexed);

  LoadReport load;
  MUGSHOT_RETURN_IF_ERROR(LoadModels(db, models, &load));
  const std::size_t loaded = load.loaded;
  spdlog::info("database {}: {} views loaded", db.path(), loaded);
  LogSkipped(db, load);

  // A restart of unchanged views takes the index's lists and the
  // calibration back from the database instead of recomputing them.
  auto prepared_key = PreparedKey(db, descriptors);
  if (prepared_key.ok() && loaded > 0) {
    RestorePrepared(db, models, *prepared_key);
  }
  const bool was_prepared = models.IsPrepared(classify);
  MUGSHOT_RETURN_IF_ERROR(PrepareModels(models, classify));
  if (prepared_key.ok() && loaded > 0 && !was_prepared) {
    (void)SavePrepared(db, models, *prepared_key);
  }
  if (prepared_key.ok()) *start_key = std::move(prepared_key).value();
  return OkStatus();
}

void SaveChangedPrepared(db::Database& db, const ModelSet& models,
                         const DescriptorOptions& descriptors,
                         const std::optional<std::string>& start_key) {
  if (auto key = PreparedKey(db, descriptors);
      key.ok() && (!start_key.has_value() || *key != *start_key) &&
      models.size() > 0) {
    (void)SavePrepared(db, models, *key);
  }
}

}  // namespace mugshot::server
