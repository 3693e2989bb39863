// Writes v1_release.db with the database code of the last release on schema
// v1 (commit 4726132: db/src/database.cc before the change log), so that
// ReleaseCompatTest opens a file that release wrote, not a retyped schema.
// It is not part of the build; to regenerate:
//   git archive 4726132 db core/include | tar -x -C /tmp/v1
//   g++ -std=c++17 -I/tmp/v1/db/include -I/tmp/v1/core/include \
//     tests/db/golden/make_v1_release.cc /tmp/v1/db/src/database.cc \
//     -lsqlite3 -lpthread -o /tmp/v1/make_v1 && /tmp/v1/make_v1 v1_release.db
// MakeV1View in release_compat_test.cc must build the same views.
#include <cstdio>

#include "mugshot/db/database.h"

namespace {

mugshot::db::StoredView Make(const char* object, int seed) {
  mugshot::db::StoredView v;
  v.object = object;
  v.descriptor.vfh.assign(mugshot::kVfhBins, 0.0f);
  for (int i = 0; i < mugshot::kVfhBins; ++i)
    v.descriptor.vfh[i] = float((i * 7 + seed * 13) % 101) / 100.0f;
  v.descriptor.color.assign(48, 0.0f);
  for (int i = 0; i < 48; ++i) v.descriptor.color[i] = float((i + seed) % 5) / 10.0f;
  v.descriptor.geometry = {0.1f + 0.01f * seed, 0.08f + 0.001f * seed, 0.07f, true};
  v.descriptor.range_m = 0.9f + 0.1f * seed;
  v.descriptor.num_points = 1000 + seed;
  v.cluster_blob = std::string("cluster-") + char('a' + seed);
  v.cluster_points = 10 + seed;
  v.cluster_quantum_m = 0.001f;
  v.plane = {0.0f, -1.0f, 0.0f, 0.5f + 0.01f * seed};
  v.metadata = {{"source", std::string("seed-") + char('0' + seed)}};
  v.created_unix_ms = 1765000000000 + seed;
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  auto db = mugshot::db::Database::Open(argv[1]);
  if (!db.ok()) return 1;
  if (!(*db)->PutSetting("descriptor_settings", "{\"vfh_bins\":308}").ok()) return 1;
  // Views 1-4 (seeds 1-4); view 2 is then deleted, leaving a gap in the ids.
  const char* objects[4] = {"mug", "mug", "bowl", "mug"};
  int64_t ids[4];
  for (int s = 0; s < 4; ++s) {
    auto r = (*db)->AddView(Make(objects[s], s + 1));
    if (!r.ok()) return 1;
    ids[s] = r->view_id;
  }
  if (!(*db)->DeleteView(ids[1]).ok()) return 1;
  std::printf("views %lld %lld %lld, deleted %lld\n", (long long)ids[0],
              (long long)ids[2], (long long)ids[3], (long long)ids[1]);
  return 0;
}
