// The views make_v1_release.cc stored in v1_release.db, every field derived
// from a seed; ReleaseCompatTest expects exactly these back. It compiles
// against the v1 release's database.h as against today's: StoredView's
// fields are the same.
#pragma once

#include <string>

#include "mugshot/db/database.h"

namespace mugshot::db::v1_golden {

inline StoredView MakeV1View(const char* object, int seed) {
  StoredView v;
  v.object = object;
  v.descriptor.vfh.assign(kVfhBins, 0.0f);
  for (int i = 0; i < kVfhBins; ++i)
    v.descriptor.vfh[i] = float((i * 7 + seed * 13) % 101) / 100.0f;
  v.descriptor.color.assign(48, 0.0f);
  for (int i = 0; i < 48; ++i)
    v.descriptor.color[i] = float((i + seed) % 5) / 10.0f;
  v.descriptor.geometry = {0.1f + 0.01f * seed, 0.08f + 0.001f * seed, 0.07f,
                           true};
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

}  // namespace mugshot::db::v1_golden
