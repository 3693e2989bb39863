// A stored view as a row of the views table: the checks a view passes
// before it is written (ValidateView), the SELECTs that read it back and
// their decoding (RowToView). Shared by the view store and the change log.
// Internal to mugshot::db.
#pragma once

#include <sqlite3.h>

#include <cstdint>

#include "mugshot/core/status.h"
#include "mugshot/db/database.h"

namespace mugshot::db::internal {

// Now, as the store writes created_ms.
int64_t NowUnixMs();

// OK when the store may write `v`: a non-empty object name, a descriptor
// that passes ValidateDescriptor (descriptor.h), a plane of 0 or 4 finite
// coefficients, a finite cluster_quantum_m >= 0 and created_unix_ms >= 0.
// kInvalidArgument naming the problem otherwise. Metadata is checked where
// it is encoded (not UTF-8: kInvalidArgument as well).
Status ValidateView(const StoredView& v);

// The view SELECTs, in the column layout RowToView reads: every view in id
// order, or the one view whose id is bound to ?1; with or without the
// cluster blob (NULL in its column). Each is one object, so the statement
// cache, keyed by address, prepares it once.
extern const char* const kSelectAllWithBlob;
extern const char* const kSelectAllNoBlob;
extern const char* const kSelectOneWithBlob;
extern const char* const kSelectOneNoBlob;

// Decodes the current row of one of the SELECTs above. kDataLoss naming the
// view id when a column holds what the store never writes (a blob of the
// wrong length, non-finite floats, out-of-range counts, bad metadata JSON).
StatusOr<StoredView> RowToView(sqlite3_stmt* s);

}  // namespace mugshot::db::internal
