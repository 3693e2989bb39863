// Writes v1_release.db with the database code of the last release on schema
// v1 (commit 4726132: db/src/database.cc before the change log), so that
// ReleaseCompatTest opens a file that release wrote, not a retyped schema.
// It is not part of the build; to regenerate:
//   git archive 4726132 db core/include | tar -x -C /tmp/v1
//   g++ -std=c++17 -I/tmp/v1/db/include -I/tmp/v1/core/include \
//     -Itests/db/golden tests/db/golden/make_v1_release.cc /tmp/v1/db/src/database.cc \
//     -lsqlite3 -lpthread -o /tmp/v1/make_v1 && /tmp/v1/make_v1 v1_release.db
#include <cstdio>

#include "mugshot/db/database.h"
#include "v1_views.h"

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  auto db = mugshot::db::Database::Open(argv[1]);
  if (!db.ok()) return 1;
  if (!(*db)->PutSetting("descriptor_settings", "{\"vfh_bins\":308}").ok()) return 1;
  // Views 1-4 (seeds 1-4); view 2 is then deleted, leaving a gap in the ids.
  const char* objects[4] = {"mug", "mug", "bowl", "mug"};
  int64_t ids[4];
  for (int s = 0; s < 4; ++s) {
    auto r = (*db)->AddView(mugshot::db::v1_golden::MakeV1View(objects[s], s + 1));
    if (!r.ok()) return 1;
    ids[s] = r->view_id;
  }
  if (!(*db)->DeleteView(ids[1]).ok()) return 1;
  std::printf("views %lld %lld %lld, deleted %lld\n", (long long)ids[0],
              (long long)ids[2], (long long)ids[3], (long long)ids[1]);
  return 0;
}
