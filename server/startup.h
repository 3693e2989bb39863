// Startup steps of mugshotd that touch the model database: the descriptor
// settings check, the optional reindex, and loading every view into the
// in-memory ModelSet.
#pragma once

#include <cstddef>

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

// Adds every stored view to models (which should be empty). Errors from the
// database or from ModelSet::Add (a corrupt row) are returned as they are.
Status LoadModels(db::Database& db, ModelSet& models, std::size_t* loaded);

// Runs the lazy per-options calibration (and the index's list build) now,
// before the server reports SERVING, so the first Classify is not the one
// that pays for it (4+ s at 100k views). Logs the time taken.
Status PrepareModels(const ModelSet& models, const ClassifyOptions& options);

}  // namespace mugshot::server
