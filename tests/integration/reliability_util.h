// Helpers shared by the reliability tests (crash_test, concurrency_test,
// overload_test): a read-only look at a mugshotd SQLite file from outside
// the server (synthetic cluster inputs come from client_views.h).
//
// DbSnapshot reads the file with its own read-only SQLite connection, so it
// sees exactly what a restarted server would load (including a WAL left
// behind by a SIGKILL). Not thread-safe; use from the test's main thread.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "client_views.h"  // ClusterOf
#include "mugshot/client/client.h"

namespace mugshot::testing {

// What the SQLite file holds, read from outside the server.
struct DbSnapshot {
  bool opened = false;
  std::string error;             // why opening or a query failed
  std::string integrity = "?";   // PRAGMA integrity_check's first row
  int64_t foreign_key_problems = -1;
  int64_t objects = -1;
  int64_t views = -1;
  int64_t empty_objects = -1;    // objects without a single view
  // Views whose blobs are not complete: wrong vfh/colour/plane lengths, an
  // empty cluster or a point count below the server's minimum.
  std::vector<std::string> partial;
  std::map<int64_t, std::string> view_object;  // view id -> object name
  std::map<std::string, int64_t> view_counts;  // object -> views
};

namespace internal {

inline bool QueryInt(sqlite3* db, const char* sql, int64_t* out,
                     std::string* error) {
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(db, sql, -1, &st, nullptr) != SQLITE_OK) {
    *error = std::string(sql) + ": " + sqlite3_errmsg(db);
    return false;
  }
  const int rc = sqlite3_step(st);
  if (rc == SQLITE_ROW) *out = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  if (rc != SQLITE_ROW) *error = std::string(sql) + ": no row";
  return rc == SQLITE_ROW;
}

}  // namespace internal

// vfh_bytes / color_bytes: the blob lengths a complete view has (float32
// per bin). min_points: the server's smallest accepted cluster.
inline DbSnapshot ReadDb(const std::string& path, int64_t vfh_bytes,
                         int64_t color_bytes, int64_t min_points) {
  DbSnapshot s;
  sqlite3* db = nullptr;
  const std::string uri = "file:" + path + "?mode=ro";
  if (sqlite3_open_v2(uri.c_str(), &db, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI,
                      nullptr) != SQLITE_OK) {
    s.error = "open " + uri + ": " + (db ? sqlite3_errmsg(db) : "no memory");
    sqlite3_close(db);
    return s;
  }
  sqlite3_busy_timeout(db, 5000);
  s.opened = true;
  auto fail = [&](const std::string& what) {
    s.error = what;
    sqlite3_close(db);
    return s;
  };
  {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &st, nullptr) !=
        SQLITE_OK) {
      return fail(std::string("integrity_check: ") + sqlite3_errmsg(db));
    }
    if (sqlite3_step(st) == SQLITE_ROW) {
      const unsigned char* t = sqlite3_column_text(st, 0);
      s.integrity = t ? reinterpret_cast<const char*>(t) : "(null)";
    }
    sqlite3_finalize(st);
  }
  int64_t fk = 0;
  {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, "PRAGMA foreign_key_check", -1, &st,
                           nullptr) != SQLITE_OK) {
      return fail(std::string("foreign_key_check: ") + sqlite3_errmsg(db));
    }
    while (sqlite3_step(st) == SQLITE_ROW) ++fk;
    sqlite3_finalize(st);
  }
  s.foreign_key_problems = fk;
  if (!internal::QueryInt(db, "SELECT count(*) FROM objects", &s.objects,
                          &s.error) ||
      !internal::QueryInt(db, "SELECT count(*) FROM views", &s.views,
                          &s.error) ||
      !internal::QueryInt(db,
                          "SELECT count(*) FROM objects o WHERE NOT EXISTS "
                          "(SELECT 1 FROM views v WHERE v.object_id = o.id)",
                          &s.empty_objects, &s.error)) {
    return fail(s.error);
  }
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(
          db,
          "SELECT v.id, o.name, length(v.vfh), length(v.color), "
          "length(v.cluster), v.cluster_points, length(v.plane) "
          "FROM views v JOIN objects o ON o.id = v.object_id ORDER BY v.id",
          -1, &st, nullptr) != SQLITE_OK) {
    return fail(std::string("select views: ") + sqlite3_errmsg(db));
  }
  while (sqlite3_step(st) == SQLITE_ROW) {
    const int64_t id = sqlite3_column_int64(st, 0);
    const unsigned char* name = sqlite3_column_text(st, 1);
    const std::string object = name ? reinterpret_cast<const char*>(name) : "";
    const int64_t vfh = sqlite3_column_int64(st, 2);
    const int64_t color = sqlite3_column_int64(st, 3);
    const int64_t cluster = sqlite3_column_int64(st, 4);
    const int64_t points = sqlite3_column_int64(st, 5);
    const int64_t plane = sqlite3_column_int64(st, 6);
    s.view_object[id] = object;
    ++s.view_counts[object];
    if (vfh != vfh_bytes || color != color_bytes || cluster <= 0 ||
        points < min_points || (plane != 0 && plane != 16)) {
      s.partial.push_back("view " + std::to_string(id) + " of '" + object +
                          "': vfh " + std::to_string(vfh) + " B, colour " +
                          std::to_string(color) + " B, cluster " +
                          std::to_string(cluster) + " B / " +
                          std::to_string(points) + " points, plane " +
                          std::to_string(plane) + " B");
    }
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return s;
}

}  // namespace mugshot::testing
