// ValidateView, the view SELECTs and RowToView (view_rows.h).
#include "view_rows.h"

#include <sqlite3.h>

#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "mugshot/core/descriptor.h"
#include "statement.h"

namespace mugshot::db::internal {
namespace {

constexpr size_t kPlaneCoefficients = 4;  // a x + b y + c z + d = 0

}  // namespace

int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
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

// Column layout shared by the SELECTs below, by index as RowToView reads it;
// only the cluster column differs between them.
#define MUGSHOT_VIEW_COLUMNS(cluster_expr)                            \
  "SELECT v.id, o.name, v.content_hash, v.vfh, v.color, v.height_m, " \
  "v.major_m, v.minor_m, v.plane_known, v.range_m, "                  \
  "v.num_points, " cluster_expr                                       \
  ", v.cluster_points, v.cluster_quantum_m, v.plane, v.metadata, "    \
  "v.created_ms FROM views v JOIN objects o ON o.id = v.object_id "

const char* const kSelectAllWithBlob =
    MUGSHOT_VIEW_COLUMNS("v.cluster") "ORDER BY v.id";
const char* const kSelectAllNoBlob =
    MUGSHOT_VIEW_COLUMNS("NULL") "ORDER BY v.id";
const char* const kSelectOneWithBlob =
    MUGSHOT_VIEW_COLUMNS("v.cluster") "WHERE v.id = ?1";
const char* const kSelectOneNoBlob =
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

}  // namespace mugshot::db::internal
