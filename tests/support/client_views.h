// Helpers shared by the integration tests that talk to mugshotd through
// mugshot::client: synthetic training views as client inputs, and the
// server's per-object view counts.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <map>
#include <string>
#include <utility>

#include "mugshot/client/client.h"
#include "synthetic_views.h"

namespace mugshot::testing {

// SyntheticView(shape, seed) as a cluster upload.
inline client::CloudInput ClusterOf(Shape shape, uint32_t seed) {
  client::CloudInput in;
  client::ClusterInput c;
  c.points = SyntheticView(shape, seed);
  in.data = std::move(c);
  in.kind = client::CloudKind::kCluster;
  return in;
}

// Object name -> view count from ListObjects; a failed call is a test
// failure and gives an empty map.
inline std::map<std::string, uint32_t> ViewCounts(const client::Client& c) {
  StatusOr<std::vector<client::ObjectInfo>> list = c.ListObjects();
  EXPECT_TRUE(list.ok()) << list.status();
  std::map<std::string, uint32_t> out;
  if (list.ok()) {
    for (const client::ObjectInfo& o : *list) out[o.name] = o.view_count;
  }
  return out;
}

}  // namespace mugshot::testing
