// Startup steps of mugshotd that touch the model database: the descriptor
// settings check, the optional reindex, loading every view into the
// in-memory ModelSet, and the prepared-models snapshot that spares a
// restart the index's list build and the calibration.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mugshot/core/classifier.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/status.h"
#include "mugshot/db/database.h"

namespace mugshot::server {

// Settings key holding DescriptorOptions::Fingerprint() of the stored views.
inline constexpr const char* kDescriptorSettingsKey = "descriptor_settings";

// First run (no setting stored): stores the fingerprint. Equal: OK.
// Different: kFailedPrecondition naming both, unless reindex is true, in
// which case every view's descriptors are recomputed from its stored cluster
// blob and plane, and the new fingerprint is stored last (so an interrupted
// reindex is redone by the next --reindex). With reindex and equal settings
// the views are recomputed too (an explicit request).
// *reindexed receives the number of views recomputed.
Status CheckDescriptorSettings(db::Database& db,
                               const DescriptorOptions& options, bool reindex,
                               std::size_t* reindexed);

// A stored view LoadModels left out of the models, and why.
struct SkippedView {
  int64_t id = 0;
  std::string object;
  Status reason;
};
struct LoadReport {
  std::size_t loaded = 0;
  std::vector<SkippedView> skipped;  // in database order
};

// Adds every stored view to models (which should be empty). A row that
// ModelSet::Add refuses as invalid (a name this version reserves, a
// descriptor it cannot use) is skipped and listed in report->skipped, so
// that one bad row never keeps the database from serving the rest; it stays
// stored until deleted (DeleteView) or reindexed. Errors reading the
// database, and any other error from Add, are returned, naming the view.
Status LoadModels(db::Database& db, ModelSet& models, LoadReport* report);

// Runs the lazy per-options calibration (and the index's list build) now,
// before the server reports SERVING, so the first Classify is not the one
// that pays for it (4+ s at 100k views). Logs the time taken.
Status PrepareModels(const ModelSet& models, const ClassifyOptions& options);

// Name of mugshotd's prepared-models snapshot (ModelSet::SavePrepared) in
// the database's derived entries.
inline constexpr const char* kPreparedEntry = "prepared_models";

// What identifies the stored views a snapshot fits: the view count, the
// change log's last sequence number and the descriptor settings. (The
// database also drops the snapshot on any change to the views.)
StatusOr<std::string> PreparedKey(db::Database& db,
                                  const DescriptorOptions& options);

// Takes back the stored snapshot (ModelSet::LoadPrepared) when its key is
// `key`. A missing, stale or unreadable snapshot is logged and ignored
// (Prepare then recomputes): it is only a cache. ModelSet::IsPrepared tells
// afterwards whether anything is left to compute.
void RestorePrepared(db::Database& db, ModelSet& models,
                     const std::string& key);

// Stores the models' snapshot under `key`. A failure (a read-only file, a
// full disk) is logged and returned; the server runs on without it.
Status SavePrepared(db::Database& db, const ModelSet& models,
                    const std::string& key);

// mugshotd's start-up on an open database, in order: CheckDescriptorSettings
// (with reindex), LoadModels (logging the views loaded and those skipped),
// then the models prepared for `classify`: from the stored snapshot when it
// fits the views, else by PrepareModels, saving the fresh snapshot. models
// should be empty. *start_key receives the views' PreparedKey (nullopt when
// it cannot be read), which SaveChangedPrepared compares at shutdown. An
// error means the server must not start.
Status StartModels(db::Database& db, const DescriptorOptions& descriptors,
                   const ClassifyOptions& classify, bool reindex,
                   ModelSet& models, std::optional<std::string>* start_key);

// At shutdown, once nothing writes (so the key and the models agree): saves
// the models' snapshot when the views changed since start_key (their
// stored snapshot is gone with the change), so that the next start reads it
// back. Does nothing for empty models or an unreadable key.
void SaveChangedPrepared(db::Database& db, const ModelSet& models,
                         const DescriptorOptions& descriptors,
                         const std::optional<std::string>& start_key);

}  // namespace mugshot::server
