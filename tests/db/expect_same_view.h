// Field-by-field comparison of two StoredViews for the db tests: floats
// compared bitwise, the cluster blob only when it was read (with_blob).
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "mugshot/db/database.h"

namespace mugshot::db {

inline void ExpectSameView(const StoredView& want, const StoredView& got,
                           bool with_blob) {
  EXPECT_EQ(got.object, want.object);
  EXPECT_EQ(got.descriptor.vfh, want.descriptor.vfh);  // bitwise-equal floats
  EXPECT_EQ(got.descriptor.color, want.descriptor.color);
  EXPECT_EQ(got.descriptor.geometry.height_m,
            want.descriptor.geometry.height_m);
  EXPECT_EQ(got.descriptor.geometry.major_m, want.descriptor.geometry.major_m);
  EXPECT_EQ(got.descriptor.geometry.minor_m, want.descriptor.geometry.minor_m);
  EXPECT_EQ(got.descriptor.geometry.plane_known,
            want.descriptor.geometry.plane_known);
  EXPECT_EQ(got.descriptor.range_m, want.descriptor.range_m);
  EXPECT_EQ(got.descriptor.num_points, want.descriptor.num_points);
  EXPECT_EQ(got.cluster_blob, with_blob ? want.cluster_blob : std::string());
  EXPECT_EQ(got.cluster_points, want.cluster_points);
  EXPECT_EQ(got.cluster_quantum_m, want.cluster_quantum_m);
  EXPECT_EQ(got.plane, want.plane);
  // An empty hash in `want` is one the store derives.
  if (!want.content_hash.empty())
    EXPECT_EQ(got.content_hash, want.content_hash);
  EXPECT_EQ(got.metadata, want.metadata);
  EXPECT_EQ(got.created_unix_ms, want.created_unix_ms);
}

}  // namespace mugshot::db
