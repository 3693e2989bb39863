// Tests for mugshot::db::Database. A raw sqlite3 connection is used as an
// independent observer of what actually reached the file.
#include "mugshot/db/database.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "expect_same_view.h"
#include "mugshot/core/classifier.h"
#include "mugshot/core/descriptor.h"

namespace mugshot::db {
namespace {

namespace fs = std::filesystem;

// A second, raw connection to the same file.
class RawDb {
 public:
  explicit RawDb(const std::string& path) {
    rc_ = sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE, nullptr);
  }
  ~RawDb() { sqlite3_close(db_); }
  bool ok() const { return rc_ == SQLITE_OK; }
  sqlite3* get() const { return db_; }

  // First column of the first row, as text ("" when there is no row).
  std::string QueryText(const std::string& sql) {
    sqlite3_stmt* st = nullptr;
    std::string out;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &st, nullptr) != SQLITE_OK) {
      ADD_FAILURE() << "prepare " << sql << ": " << sqlite3_errmsg(db_);
      return out;
    }
    if (sqlite3_step(st) == SQLITE_ROW) {
      const unsigned char* p = sqlite3_column_text(st, 0);
      if (p != nullptr) out.assign(reinterpret_cast<const char*>(p));
    }
    sqlite3_finalize(st);
    return out;
  }
  int64_t QueryInt(const std::string& sql) {
    return std::stoll("0" + QueryText(sql));
  }
  int Exec(const std::string& sql) {
    return sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr);
  }

 private:
  sqlite3* db_ = nullptr;
  int rc_ = SQLITE_ERROR;
};

// A view whose every field depends on `seed`, with no clock or randomness.
StoredView MakeView(const std::string& object, int seed) {
  StoredView v;
  v.object = object;
  v.descriptor.vfh.resize(kVfhBins);
  for (int i = 0; i < kVfhBins; ++i) {
    v.descriptor.vfh[i] = static_cast<float>((i * 7 + seed) % 101 + 1) / 4096.f;
  }
  v.descriptor.vfh[0] = 1e-38f;  // denormal-adjacent: must survive exactly
  v.descriptor.color.resize(3 * 8);
  for (size_t i = 0; i < v.descriptor.color.size(); ++i) {
    v.descriptor.color[i] = 0.125f * static_cast<float>((i + seed) % 8);
  }
  v.descriptor.geometry = {0.1f + 0.01f * seed, 0.2f + 0.01f * seed,
                           0.05f + 0.001f * seed, seed % 2 == 0};
  v.descriptor.range_m = 0.75f + 0.1f * seed;
  v.descriptor.num_points = 1000 + seed;
  v.cluster_blob = std::string("\x00\x01packed\xff", 9) + std::to_string(seed);
  v.cluster_points = 500u + static_cast<uint32_t>(seed);
  v.cluster_quantum_m = 0.002f;
  v.plane = {0.0f, -1.0f, 0.0f, 0.7f + 0.01f * seed};
  v.content_hash = "hash-" + std::to_string(seed);
  v.metadata = {{"sensor", "kinect"}, {"seed", std::to_string(seed)}};
  v.created_unix_ms = 1700000000000 + seed;
  return v;
}

class DatabaseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::path(::testing::TempDir()) / "mugshot_db_XXXXXX");
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    path_ = (dir_ / "models.db").string();
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::unique_ptr<Database> OpenOrDie() {
    auto db = Database::Open(path_);
    EXPECT_TRUE(db.ok()) << db.status();
    return db.ok() ? std::move(db).value() : nullptr;
  }

  fs::path dir_;
  std::string path_;
};

TEST_F(DatabaseTest, OpenCreatesSchemaInWalMode) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(db->path(), path_);
  EXPECT_TRUE(fs::exists(path_));

  RawDb raw(path_);
  ASSERT_TRUE(raw.ok());
  EXPECT_EQ(raw.QueryText("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(raw.QueryInt("PRAGMA user_version"), 3);
  EXPECT_EQ(raw.QueryInt("PRAGMA application_id"), 0x4D554753);
  for (const char* table :
       {"objects", "views", "settings", "changes", "derived"}) {
    EXPECT_EQ(raw.QueryInt(std::string("SELECT COUNT(*) FROM sqlite_schema "
                                       "WHERE type='table' AND name='") +
                           table + "'"),
              1)
        << table;
  }
  // ON DELETE CASCADE is declared on views.object_id.
  EXPECT_EQ(raw.QueryText("SELECT on_delete FROM pragma_foreign_key_list("
                          "'views')"),
            "CASCADE");
  EXPECT_TRUE(db->IntegrityCheck().ok());
  EXPECT_EQ(*db->ViewCount(), 0);
  EXPECT_EQ(*db->ObjectCount(), 0);
}

// synchronous is a setting of each connection, not of the file, so only the
// store's own connection can say it: a raw connection would report its own
// default. FULL is what makes an acknowledged write survive a power loss.
TEST_F(DatabaseTest, EveryWriteIsDurableWalWithSynchronousFull) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  auto d = db->GetDurability();
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->journal_mode, "wal");
  EXPECT_EQ(d->synchronous, 2) << "PRAGMA synchronous is not FULL";
  // A reopened file is configured the same way.
  db.reset();
  auto again = OpenOrDie();
  ASSERT_NE(again, nullptr);
  EXPECT_EQ(again->GetDurability()->synchronous, 2);
}

TEST_F(DatabaseTest, ReopenIsIdempotentAndKeepsEverything) {
  StoredView a = MakeView("mug", 1);
  StoredView b = MakeView("bowl", 2);
  int64_t id_a = 0, id_b = 0;
  {
    auto db = OpenOrDie();
    ASSERT_NE(db, nullptr);
    id_a = db->AddView(a)->view_id;
    id_b = db->AddView(b)->view_id;
    ASSERT_TRUE(db->PutSetting("vfh.radius", "0.03").ok());
  }
  int64_t schema_rows = 0;
  {
    RawDb raw(path_);
    schema_rows = raw.QueryInt("SELECT COUNT(*) FROM sqlite_schema");
  }
  for (int round = 0; round < 2; ++round) {
    auto db = OpenOrDie();
    ASSERT_NE(db, nullptr);
    EXPECT_EQ(*db->ViewCount(), 2);
    EXPECT_EQ(*db->ObjectCount(), 2);
    auto got_a = db->GetView(id_a, true);
    ASSERT_TRUE(got_a.ok()) << got_a.status();
    ASSERT_TRUE(got_a->has_value());
    ExpectSameView(a, **got_a, true);
    auto got_b = db->GetView(id_b, true);
    ASSERT_TRUE(got_b.ok() && got_b->has_value());
    ExpectSameView(b, **got_b, true);
    EXPECT_EQ(db->GetSetting("vfh.radius")->value_or("absent"), "0.03");
  }
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("PRAGMA user_version"), 3);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM sqlite_schema"), schema_rows);
}

TEST_F(DatabaseTest, AddAndGetRoundTripExactValues) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView v = MakeView("mug", 3);
  auto added = db->AddView(v);
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_TRUE(added->created);
  EXPECT_GT(added->view_id, 0);

  auto with = db->GetView(added->view_id, true);
  ASSERT_TRUE(with.ok()) << with.status();
  ASSERT_TRUE(with->has_value());
  EXPECT_EQ((*with)->id, added->view_id);
  ExpectSameView(v, **with, true);

  auto without = db->GetView(added->view_id, false);
  ASSERT_TRUE(without.ok() && without->has_value());
  ExpectSameView(v, **without, false);

  // The blob columns hold float32 little-endian: 308 * 4 bytes of vfh.
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("SELECT length(vfh) FROM views"), kVfhBins * 4);
  EXPECT_EQ(raw.QueryInt("SELECT length(color) FROM views"), 24 * 4);
  EXPECT_EQ(raw.QueryInt("SELECT length(plane) FROM views"), 16);
  // 0.125f * 3 = 0.375f = 0x3EC00000 -> bytes 00 00 C0 3E.
  EXPECT_EQ(raw.QueryText("SELECT hex(substr(color, 1, 4)) FROM views"),
            "0000C03E");
}

TEST_F(DatabaseTest, EmptyOptionalFieldsRoundTrip) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView v = MakeView("plain", 4);
  v.descriptor.color.clear();
  v.plane.clear();
  v.cluster_blob.clear();
  v.metadata.clear();
  auto added = db->AddView(v);
  ASSERT_TRUE(added.ok()) << added.status();
  auto got = db->GetView(added->view_id, true);
  ASSERT_TRUE(got.ok() && got->has_value()) << got.status();
  ExpectSameView(v, **got, true);
}

TEST_F(DatabaseTest, CreatedTimeDefaultsToNow) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView v = MakeView("mug", 5);
  v.created_unix_ms = 0;
  auto added = db->AddView(v);
  ASSERT_TRUE(added.ok()) << added.status();
  auto got = db->GetView(added->view_id, false);
  ASSERT_TRUE(got.ok() && got->has_value());
  // After 2023-01-01: a timestamp was filled in, in milliseconds.
  EXPECT_GT((*got)->created_unix_ms, int64_t{1672531200000});
}

TEST_F(DatabaseTest, DuplicateContentIsStoredOnce) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView v = MakeView("mug", 6);
  auto first = db->AddView(v);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE(first->created);

  StoredView again = v;
  again.descriptor.range_m = 9.0f;  // same hash wins: stored value unchanged
  auto second = db->AddView(again);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_FALSE(second->created);
  EXPECT_EQ(second->view_id, first->view_id);
  EXPECT_EQ(*db->ViewCount(), 1);
  EXPECT_EQ(*db->ObjectCount(), 1);
  EXPECT_EQ((*db->GetView(first->view_id, false))->descriptor.range_m,
            v.descriptor.range_m);

  // The same hash under another object is a different view.
  StoredView other = v;
  other.object = "cup";
  auto third = db->AddView(other);
  ASSERT_TRUE(third.ok()) << third.status();
  EXPECT_TRUE(third->created);
  EXPECT_NE(third->view_id, first->view_id);
  EXPECT_EQ(*db->ViewCount(), 2);
}

TEST_F(DatabaseTest, EmptyContentHashIsDerivedFromContent) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView v = MakeView("mug", 7);
  v.content_hash.clear();
  auto first = db->AddView(v);
  ASSERT_TRUE(first.ok()) << first.status();
  auto second = db->AddView(v);
  ASSERT_TRUE(second.ok());
  EXPECT_FALSE(second->created);
  EXPECT_EQ(second->view_id, first->view_id);
  auto got = db->GetView(first->view_id, false);
  EXPECT_EQ((*got)->content_hash.rfind("fnv1a64:", 0), 0u)
      << (*got)->content_hash;

  StoredView changed = v;
  changed.descriptor.vfh[10] += 0.5f;
  auto third = db->AddView(changed);
  ASSERT_TRUE(third.ok());
  EXPECT_TRUE(third->created);
  EXPECT_EQ(*db->ViewCount(), 2);
}

TEST_F(DatabaseTest, ListObjectsAggregatesGeometry) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView m1 = MakeView("mug", 1);
  m1.descriptor.geometry = {0.10f, 0.30f, 0.20f, true};
  m1.created_unix_ms = 1000;
  StoredView m2 = MakeView("mug", 2);
  m2.descriptor.geometry = {0.30f, 0.10f, 0.04f, false};
  m2.created_unix_ms = 2000;
  StoredView b1 = MakeView("bowl", 3);
  b1.descriptor.geometry = {0.05f, 0.15f, 0.15f, true};
  b1.created_unix_ms = 3000;
  for (const auto* v : {&m1, &m2, &b1}) ASSERT_TRUE(db->AddView(*v).ok());

  auto list = db->ListObjects();
  ASSERT_TRUE(list.ok()) << list.status();
  ASSERT_EQ(list->size(), 2u);
  const ObjectSummary& bowl = (*list)[0];  // ordered by name
  const ObjectSummary& mug = (*list)[1];
  EXPECT_EQ(bowl.name, "bowl");
  EXPECT_EQ(bowl.view_count, 1);
  EXPECT_FLOAT_EQ(bowl.mean.height_m, 0.05f);
  EXPECT_FLOAT_EQ(bowl.min.major_m, 0.15f);
  EXPECT_TRUE(bowl.mean.plane_known);
  EXPECT_EQ(bowl.created_unix_ms, 3000);

  EXPECT_EQ(mug.name, "mug");
  EXPECT_EQ(mug.view_count, 2);
  EXPECT_FLOAT_EQ(mug.mean.height_m, 0.20f);
  EXPECT_FLOAT_EQ(mug.mean.major_m, 0.20f);
  EXPECT_FLOAT_EQ(mug.mean.minor_m, 0.12f);
  EXPECT_FLOAT_EQ(mug.min.height_m, 0.10f);
  EXPECT_FLOAT_EQ(mug.min.major_m, 0.10f);
  EXPECT_FLOAT_EQ(mug.min.minor_m, 0.04f);
  EXPECT_FLOAT_EQ(mug.max.height_m, 0.30f);
  EXPECT_FLOAT_EQ(mug.max.major_m, 0.30f);
  EXPECT_FLOAT_EQ(mug.max.minor_m, 0.20f);
  EXPECT_FALSE(mug.mean.plane_known);  // not every view knew its plane
  EXPECT_FALSE(mug.min.plane_known);
  EXPECT_TRUE(mug.max.plane_known);
  EXPECT_EQ(mug.created_unix_ms, 1000);  // the first view created the object
}

TEST_F(DatabaseTest, DeleteObjectCascadesToViews) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  ASSERT_TRUE(db->AddView(MakeView("mug", 1)).ok());
  ASSERT_TRUE(db->AddView(MakeView("mug", 2)).ok());
  auto keep = db->AddView(MakeView("bowl", 3));
  ASSERT_TRUE(keep.ok());

  auto deleted = db->DeleteObject("mug");
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_EQ(*deleted, 2);
  EXPECT_EQ(*db->ViewCount(), 1);
  EXPECT_EQ(*db->ObjectCount(), 1);
  {
    RawDb raw(path_);
    EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM views"), 1);
    EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM objects WHERE name='mug'"), 0);
  }
  EXPECT_TRUE(db->GetView(keep->view_id, false)->has_value());

  auto again = db->DeleteObject("mug");
  EXPECT_EQ(again.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(db->DeleteObject("").status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(db->IntegrityCheck().ok());
}

TEST_F(DatabaseTest, DeleteViewAndNotFoundCases) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  auto v1 = db->AddView(MakeView("mug", 1));
  auto v2 = db->AddView(MakeView("mug", 2));
  ASSERT_TRUE(v1.ok() && v2.ok());

  ASSERT_TRUE(db->DeleteView(v1->view_id).ok());
  EXPECT_EQ(*db->ViewCount(), 1);
  EXPECT_EQ(db->DeleteView(v1->view_id).code(), StatusCode::kNotFound);
  EXPECT_EQ(db->DeleteView(424242).code(), StatusCode::kNotFound);
  auto missing = db->GetView(v1->view_id, true);
  ASSERT_TRUE(missing.ok());
  EXPECT_FALSE(missing->has_value());
  EXPECT_EQ(
      db->UpdateDescriptor(v1->view_id, MakeView("mug", 9).descriptor).code(),
      StatusCode::kNotFound);

  // The object goes with its last view.
  EXPECT_EQ(*db->ObjectCount(), 1);
  ASSERT_TRUE(db->DeleteView(v2->view_id).ok());
  EXPECT_EQ(*db->ObjectCount(), 0);
  EXPECT_TRUE(db->ListObjects()->empty());

  // Ids of deleted views are never handed out again.
  auto v3 = db->AddView(MakeView("mug", 3));
  ASSERT_TRUE(v3.ok());
  EXPECT_GT(v3->view_id, v2->view_id);
}

TEST_F(DatabaseTest, UpdateDescriptorReplacesDescriptorOnly) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView v = MakeView("mug", 1);
  auto added = db->AddView(v);
  ASSERT_TRUE(added.ok());
  ViewDescriptor d = MakeView("other", 8).descriptor;
  d.color.clear();
  ASSERT_TRUE(db->UpdateDescriptor(added->view_id, d).ok());
  StoredView want = v;
  want.descriptor = d;
  auto got = db->GetView(added->view_id, true);
  ASSERT_TRUE(got.ok() && got->has_value());
  ExpectSameView(want, **got, true);

  ViewDescriptor bad = d;
  bad.vfh.pop_back();
  EXPECT_EQ(db->UpdateDescriptor(added->view_id, bad).code(),
            StatusCode::kInvalidArgument);
  ExpectSameView(want, **db->GetView(added->view_id, true), true);
}

TEST_F(DatabaseTest, ForEachViewInIdOrderWithAndWithoutBlobs) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  std::vector<StoredView> views;
  std::vector<int64_t> ids;
  // Interleave objects so id order differs from name order.
  for (int i = 0; i < 6; ++i) {
    views.push_back(MakeView(i % 2 ? "alpha" : "zulu", i));
    auto r = db->AddView(views.back());
    ASSERT_TRUE(r.ok());
    ids.push_back(r->view_id);
  }
  for (bool with_blobs : {true, false}) {
    std::vector<StoredView> seen;
    ASSERT_TRUE(db->ForEachView(with_blobs, [&](StoredView&& v) {
                    seen.push_back(std::move(v));
                  }).ok());
    ASSERT_EQ(seen.size(), views.size());
    for (size_t i = 0; i < seen.size(); ++i) {
      EXPECT_EQ(seen[i].id, ids[i]);
      ExpectSameView(views[i], seen[i], with_blobs);
    }
  }
}

TEST_F(DatabaseTest, SqlLookingAndNonAsciiNamesRoundTripVerbatim) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  const std::vector<std::string> names = {
      "x'); DROP TABLE views;--",
      "Robert\"); DELETE FROM objects; --",
      "Tasse \xE2\x98\x95 \xE6\x97\xA5\xE6\x9C\xAC",  // "Tasse ☕ 日本"
      std::string("raw\xFF\xFE bytes"),               // not UTF-8
      std::string("nul\0inside", 10),
      "%_*?",
  };
  std::vector<int64_t> ids;
  for (size_t i = 0; i < names.size(); ++i) {
    StoredView v = MakeView(names[i], static_cast<int>(i));
    v.metadata = {{"note", "'; DROP TABLE settings; --"},
                  {"\xC3\xA9t\xC3\xA9", "\xE2\x82\xAC"}};
    auto r = db->AddView(v);
    ASSERT_TRUE(r.ok()) << r.status();
    ids.push_back(r->view_id);
  }
  ASSERT_TRUE(db->PutSetting("k'); DROP TABLE objects;--", "v'--").ok());

  EXPECT_EQ(*db->ObjectCount(), static_cast<int64_t>(names.size()));
  for (size_t i = 0; i < names.size(); ++i) {
    auto got = db->GetView(ids[i], false);
    ASSERT_TRUE(got.ok() && got->has_value()) << got.status();
    EXPECT_EQ((*got)->object, names[i]);
    EXPECT_EQ((*got)->metadata.at("note"), "'; DROP TABLE settings; --");
    EXPECT_EQ((*got)->metadata.at("\xC3\xA9t\xC3\xA9"), "\xE2\x82\xAC");
  }
  auto list = db->ListObjects();
  ASSERT_TRUE(list.ok());
  std::vector<std::string> listed;
  for (const auto& o : *list) listed.push_back(o.name);
  std::vector<std::string> sorted = names;
  std::sort(sorted.begin(), sorted.end());  // byte order == BINARY collation
  EXPECT_EQ(listed, sorted);
  EXPECT_EQ(db->GetSetting("k'); DROP TABLE objects;--")->value_or(""), "v'--");

  // The "nul\0inside" object is distinct from "nul".
  EXPECT_EQ(db->DeleteObject("nul").status().code(), StatusCode::kNotFound);
  auto del = db->DeleteObject(std::string("nul\0inside", 10));
  ASSERT_TRUE(del.ok()) << del.status();
  EXPECT_EQ(*del, 1);
  EXPECT_TRUE(db->IntegrityCheck().ok());
}

TEST_F(DatabaseTest, SettingsGetPut) {
  {
    auto db = OpenOrDie();
    ASSERT_NE(db, nullptr);
    auto missing = db->GetSetting("descriptor.version");
    ASSERT_TRUE(missing.ok()) << missing.status();
    EXPECT_FALSE(missing->has_value());
    ASSERT_TRUE(db->PutSetting("descriptor.version", "1").ok());
    ASSERT_TRUE(db->PutSetting("descriptor.version", "2").ok());
    ASSERT_TRUE(db->PutSetting("empty", "").ok());
    EXPECT_EQ(db->GetSetting("descriptor.version")->value_or(""), "2");
    auto empty = db->GetSetting("empty");
    ASSERT_TRUE(empty.ok() && empty->has_value());
    EXPECT_EQ(**empty, "");
    EXPECT_EQ(db->PutSetting("", "x").code(), StatusCode::kInvalidArgument);
  }
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(db->GetSetting("descriptor.version")->value_or(""), "2");
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM settings"), 2);
}

TEST_F(DatabaseTest, InvalidViewsAreRejectedAndLeaveDbUnchanged) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<std::pair<const char*, StoredView>> bad;
  auto with = [&](const char* what, auto mutate) {
    StoredView v = MakeView("mug", 1);
    mutate(v);
    bad.emplace_back(what, std::move(v));
  };
  with("short vfh", [](StoredView& v) { v.descriptor.vfh.pop_back(); });
  with("long vfh", [](StoredView& v) { v.descriptor.vfh.push_back(0.f); });
  with("empty vfh", [](StoredView& v) { v.descriptor.vfh.clear(); });
  with("nan vfh", [&](StoredView& v) { v.descriptor.vfh[5] = nan; });
  with("inf color", [&](StoredView& v) { v.descriptor.color[0] = inf; });
  with("color not 3n", [](StoredView& v) { v.descriptor.color.pop_back(); });
  with("nan height",
       [&](StoredView& v) { v.descriptor.geometry.height_m = nan; });
  with("inf range", [&](StoredView& v) { v.descriptor.range_m = -inf; });
  with("empty name", [](StoredView& v) { v.object.clear(); });
  with("plane of 3", [](StoredView& v) { v.plane.pop_back(); });
  with("nan plane", [&](StoredView& v) { v.plane[3] = nan; });
  with("nan quantum", [&](StoredView& v) { v.cluster_quantum_m = nan; });
  with("negative points", [](StoredView& v) { v.descriptor.num_points = -1; });
  with("non-utf8 metadata",
       [](StoredView& v) { v.metadata["k"] = std::string("\xFF", 1); });
  for (const auto& [what, v] : bad) {
    auto r = db->AddView(v);
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << what;
  }
  EXPECT_EQ(*db->ViewCount(), 0);
  EXPECT_EQ(*db->ObjectCount(), 0);
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM views"), 0);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM objects"), 0);
}

// A negative bin, which the classifier cannot index, is refused by every
// write before anything reaches the file: AddView, AddViews,
// UpdateDescriptor and a replicated add.
TEST_F(DatabaseTest, NegativeBinIsRefusedAndNothingIsWritten) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  StoredView bad = MakeView("mug", 1);
  bad.descriptor.vfh[17] = -0.25f;

  auto added = db->AddView(bad);
  EXPECT_EQ(added.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(added.status().message().find("vfh bin 17 is -0.25"),
            std::string::npos)
      << added.status();
  auto batch = db->AddViews({bad});
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->size(), 1u);
  EXPECT_EQ((*batch)[0].status().code(), StatusCode::kInvalidArgument);
  Change change;
  change.seq = 1;
  change.view_id = 1;
  change.object = bad.object;
  change.view = bad;
  change.view->id = 1;
  EXPECT_EQ(db->ApplyChange(change).status().code(),
            StatusCode::kInvalidArgument);
  {
    RawDb raw(path_);
    EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM views"), 0);
    EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM objects"), 0);
    EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM changes"), 0);
  }

  const StoredView good = MakeView("mug", 2);
  auto stored = db->AddView(good);
  ASSERT_TRUE(stored.ok()) << stored.status();
  ViewDescriptor negative_colour = good.descriptor;
  negative_colour.color[4] = -1.0f;
  const Status updated = db->UpdateDescriptor(stored->view_id, negative_colour);
  EXPECT_EQ(updated.code(), StatusCode::kInvalidArgument) << updated;
  EXPECT_NE(updated.message().find("colour bin 4 is -1"), std::string::npos)
      << updated;
  auto row = db->GetView(stored->view_id, true);
  ASSERT_TRUE(row.ok() && row->has_value());
  ExpectSameView(good, **row, true);
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM changes"), 1);
}

// One table of descriptors through both gates: the store's AddView and the
// classifier's Add and Classify give the same answer for each, so nothing
// the store accepts fails to index.
TEST_F(DatabaseTest, TheStoreAndTheClassifierAcceptAndRefuseTheSameCases) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  struct Case {
    const char* name;
    std::function<void(ViewDescriptor&)> mutate;
    bool valid;
  };
  const std::vector<Case> cases = {
      {"as made", [](ViewDescriptor&) {}, true},
      {"zero bins",
       [](ViewDescriptor& d) {
         std::fill(d.vfh.begin(), d.vfh.end(), 0.0f);
         std::fill(d.color.begin(), d.color.end(), 0.0f);
       },
       true},
      {"negative zero bin", [](ViewDescriptor& d) { d.vfh[3] = -0.0f; }, true},
      {"no colour", [](ViewDescriptor& d) { d.color.clear(); }, true},
      {"range 0", [](ViewDescriptor& d) { d.range_m = 0.0f; }, true},
      {"no points", [](ViewDescriptor& d) { d.num_points = 0; }, true},
      {"negative vfh bin", [](ViewDescriptor& d) { d.vfh[17] = -0.25f; },
       false},
      {"tiny negative vfh bin", [](ViewDescriptor& d) { d.vfh[0] = -1e-38f; },
       false},
      {"nan vfh bin", [&](ViewDescriptor& d) { d.vfh[5] = nan; }, false},
      {"inf vfh bin", [&](ViewDescriptor& d) { d.vfh[300] = inf; }, false},
      {"short vfh", [](ViewDescriptor& d) { d.vfh.pop_back(); }, false},
      {"long vfh", [](ViewDescriptor& d) { d.vfh.push_back(0.0f); }, false},
      {"negative colour bin", [](ViewDescriptor& d) { d.color[4] = -1.0f; },
       false},
      {"nan colour bin", [&](ViewDescriptor& d) { d.color[0] = nan; }, false},
      {"colour not 3n", [](ViewDescriptor& d) { d.color.pop_back(); }, false},
      {"nan height", [&](ViewDescriptor& d) { d.geometry.height_m = nan; },
       false},
      {"inf major", [&](ViewDescriptor& d) { d.geometry.major_m = inf; },
       false},
      {"nan minor", [&](ViewDescriptor& d) { d.geometry.minor_m = nan; },
       false},
      {"negative range", [](ViewDescriptor& d) { d.range_m = -0.5f; }, false},
      {"nan range", [&](ViewDescriptor& d) { d.range_m = nan; }, false},
      {"negative points", [](ViewDescriptor& d) { d.num_points = -1; }, false},
  };
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  ModelSet known;  // two good views, so that Classify gets to the query
  ASSERT_TRUE(known.Add({1, "mug", MakeView("mug", 1).descriptor}).ok());
  ASSERT_TRUE(known.Add({2, "bowl", MakeView("bowl", 2).descriptor}).ok());
  ModelSet models;
  int64_t next_id = 1;
  for (const Case& c : cases) {
    StoredView v = MakeView("mug", 3);
    v.content_hash = c.name;  // distinct rows, so each case stores its own
    c.mutate(v.descriptor);
    const StatusCode want =
        c.valid ? StatusCode::kOk : StatusCode::kInvalidArgument;
    const Status stored = db->AddView(v).status();
    const Status indexed = models.Add({next_id++, "mug", v.descriptor});
    const Status classified =
        known.Classify(v.descriptor, ClassifyOptions()).status();
    EXPECT_EQ(stored.code(), want) << c.name << ": " << stored;
    EXPECT_EQ(indexed.code(), want) << c.name << ": " << indexed;
    EXPECT_EQ(classified.code(), want) << c.name << ": " << classified;
    if (!c.valid) {  // refused for the same stated reason
      EXPECT_EQ(indexed.message(), "view: " + stored.message()) << c.name;
      EXPECT_EQ(classified.message(), "query: " + stored.message()) << c.name;
    }
  }
  int64_t valid = 0;
  for (const Case& c : cases) valid += c.valid ? 1 : 0;
  EXPECT_EQ(*db->ViewCount(), valid);
  EXPECT_EQ(models.size(), static_cast<std::size_t>(valid));
}

TEST_F(DatabaseTest, FileThatIsNotADatabaseIsDataLoss) {
  const std::string junk(8192, 'J');
  {
    std::ofstream out(path_, std::ios::binary);
    out << "this is not an sqlite file\n" << junk;
  }
  auto db = Database::Open(path_);
  ASSERT_FALSE(db.ok());
  EXPECT_EQ(db.status().code(), StatusCode::kDataLoss) << db.status();
  EXPECT_NE(db.status().message().find(path_), std::string::npos)
      << db.status();
  // The file was not touched.
  std::ifstream in(path_, std::ios::binary);
  std::string content((std::istreambuf_iterator<char>(in)),
                      std::istreambuf_iterator<char>());
  EXPECT_EQ(content, "this is not an sqlite file\n" + junk);
}

TEST_F(DatabaseTest, NewerSchemaVersionIsFailedPrecondition) {
  { ASSERT_NE(OpenOrDie(), nullptr); }
  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("PRAGMA user_version=7"), SQLITE_OK);
  }
  auto db = Database::Open(path_);
  ASSERT_FALSE(db.ok());
  EXPECT_EQ(db.status().code(), StatusCode::kFailedPrecondition) << db.status();
  EXPECT_NE(db.status().message().find("7"), std::string::npos);
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("PRAGMA user_version"), 7);  // left alone
}

TEST_F(DatabaseTest, ForeignSqliteDatabaseIsRefused) {
  {
    sqlite3* raw = nullptr;
    ASSERT_EQ(sqlite3_open(path_.c_str(), &raw), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(raw, "CREATE TABLE invoices(id INTEGER)", nullptr,
                           nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(raw);
  }
  auto db = Database::Open(path_);
  EXPECT_EQ(db.status().code(), StatusCode::kFailedPrecondition) << db.status();
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM sqlite_schema"), 1);
}

TEST_F(DatabaseTest, MissingDirectoryIsInvalidArgumentWithPath) {
  const std::string bad = (dir_ / "no" / "such" / "dir" / "m.db").string();
  auto db = Database::Open(bad);
  ASSERT_FALSE(db.ok());
  EXPECT_EQ(db.status().code(), StatusCode::kInvalidArgument) << db.status();
  EXPECT_NE(db.status().message().find(bad), std::string::npos);
  EXPECT_EQ(Database::Open("").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Database::Open(dir_.string()).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(DatabaseTest, CorruptRowIsDataLossNamingTheView) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  auto good = db->AddView(MakeView("mug", 1));
  auto broken = db->AddView(MakeView("mug", 2));
  ASSERT_TRUE(good.ok() && broken.ok());
  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("UPDATE views SET vfh = x'0001020304' WHERE id = " +
                       std::to_string(broken->view_id)),
              SQLITE_OK);
  }
  const std::string name = "view " + std::to_string(broken->view_id);
  auto got = db->GetView(broken->view_id, false);
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(got.status().message().find(name), std::string::npos)
      << got.status();
  EXPECT_TRUE(db->GetView(good->view_id, false)->has_value());

  int delivered = 0;
  Status walk = db->ForEachView(false, [&](StoredView&&) { ++delivered; });
  EXPECT_EQ(walk.code(), StatusCode::kDataLoss);
  EXPECT_NE(walk.message().find(name), std::string::npos) << walk;
  EXPECT_EQ(delivered, 1);

  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("UPDATE views SET vfh = zeroblob(1232), metadata = "
                       "'{not json' WHERE id = " +
                       std::to_string(broken->view_id)),
              SQLITE_OK);
  }
  got = db->GetView(broken->view_id, false);
  EXPECT_EQ(got.status().code(), StatusCode::kDataLoss) << got.status();
  // The file itself is sound: the damage is in our data, not SQLite's.
  EXPECT_TRUE(db->IntegrityCheck().ok());
}

TEST_F(DatabaseTest, IntegrityCheckReportsForeignKeyViolations) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  ASSERT_TRUE(db->AddView(MakeView("mug", 1)).ok());
  EXPECT_TRUE(db->IntegrityCheck().ok());
  {
    // A connection without foreign_keys=ON can orphan a view.
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("DELETE FROM objects"), SQLITE_OK);
  }
  Status s = db->IntegrityCheck();
  EXPECT_EQ(s.code(), StatusCode::kDataLoss) << s;
  EXPECT_NE(s.message().find("views"), std::string::npos) << s;
}

TEST_F(DatabaseTest, ConcurrentAddViewFromFourThreadsAllLand) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  constexpr int kThreads = 4;
  constexpr int kPerThread = 40;
  std::vector<std::vector<AddResult>> results(kThreads);
  std::vector<int> failures(kThreads, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kPerThread; ++i) {
        // Half go to a shared object, so get-or-create races too.
        const std::string object =
            i % 2 ? "shared" : "thread" + std::to_string(t);
        StoredView v = MakeView(object, t * 1000 + i);
        auto r = db->AddView(v);
        if (!r.ok()) {
          ++failures[t];
          continue;
        }
        results[t].push_back(*r);
      }
      // Every thread adds the same content: exactly one creates it.
      auto r = db->AddView(MakeView("shared", -1));
      if (r.ok()) {
        results[t].push_back(*r);
      } else {
        ++failures[t];
      }
    });
  }
  for (auto& th : threads) th.join();

  int created = 0;
  std::vector<int64_t> common_ids;
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_EQ(failures[t], 0) << "thread " << t;
    for (size_t i = 0; i < results[t].size(); ++i) {
      if (i + 1 == results[t].size()) {
        common_ids.push_back(results[t][i].view_id);
        created += results[t][i].created ? 1 : 0;
      } else {
        EXPECT_TRUE(results[t][i].created);
      }
    }
  }
  EXPECT_EQ(created, 1);
  ASSERT_EQ(common_ids.size(), static_cast<size_t>(kThreads));
  for (int64_t id : common_ids) EXPECT_EQ(id, common_ids[0]);
  EXPECT_EQ(*db->ViewCount(), kThreads * kPerThread + 1);
  EXPECT_EQ(*db->ObjectCount(), kThreads + 1);
  EXPECT_TRUE(db->IntegrityCheck().ok());
}

TEST_F(DatabaseTest, AcknowledgedWriteSurvivesProcessCrash) {
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    // Child: write, then die without closing (no checkpoint, no destructor).
    auto db = Database::Open(path_);
    if (!db.ok()) _exit(2);
    auto r = (*db)->AddView(MakeView("survivor", 1));
    _exit(r.ok() && r->created ? 0 : 3);
  }
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  ASSERT_TRUE(WIFEXITED(wstatus));
  ASSERT_EQ(WEXITSTATUS(wstatus), 0);
  // The commit lives only in the WAL: the main file was never checkpointed.
  EXPECT_TRUE(fs::exists(path_ + "-wal"));
  EXPECT_GT(fs::file_size(path_ + "-wal"), 0u);

  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->ViewCount(), 1);
  auto list = db->ListObjects();
  ASSERT_TRUE(list.ok() && list->size() == 1);
  EXPECT_EQ((*list)[0].name, "survivor");
  EXPECT_TRUE(db->IntegrityCheck().ok());
}

TEST_F(DatabaseTest, WriteLockHeldElsewhereIsUnavailable) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  RawDb raw(path_);
  ASSERT_EQ(raw.Exec("BEGIN IMMEDIATE"), SQLITE_OK);
  // Waits out the busy timeout (5 s), then gives up.
  auto add = db->AddView(MakeView("mug", 1));
  EXPECT_EQ(add.status().code(), StatusCode::kUnavailable) << add.status();
  // WAL: readers are not blocked by the writer.
  EXPECT_EQ(*db->ViewCount(), 0);
  ASSERT_EQ(raw.Exec("ROLLBACK"), SQLITE_OK);
  EXPECT_TRUE(db->PutSetting("k", "v").ok());
  EXPECT_TRUE(db->AddView(MakeView("mug", 1)).ok());
  EXPECT_EQ(*db->ObjectCount(), 1);
}

TEST_F(DatabaseTest, SizeBytesCountsFileAndWal) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  for (int i = 0; i < 20; ++i)
    ASSERT_TRUE(db->AddView(MakeView("mug", i)).ok());
  const int64_t want =
      static_cast<int64_t>(fs::file_size(path_)) +
      (fs::exists(path_ + "-wal")
           ? static_cast<int64_t>(fs::file_size(path_ + "-wal"))
           : 0);
  EXPECT_EQ(db->SizeBytes(), want);
  // 20 views carry at least their vfh blobs.
  EXPECT_GT(db->SizeBytes(), 20 * kVfhBins * 4);
  std::printf("[figure] db size with 20 views: %lld bytes\n",
              static_cast<long long>(db->SizeBytes()));
}

TEST(DatabaseMemoryTest, InMemoryDatabaseWorks) {
  auto db = Database::Open(":memory:");
  ASSERT_TRUE(db.ok()) << db.status();
  auto r = (*db)->AddView(MakeView("mug", 1));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(*(*db)->ViewCount(), 1);
  EXPECT_GT((*db)->SizeBytes(), 0);
  EXPECT_TRUE((*db)->IntegrityCheck().ok());
}

// ------------------------------------------------------------ change log

TEST_F(DatabaseTest, ChangeLogRecordsEveryAddAndDeleteInOrder) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->LatestSeq(), 0);
  const int64_t a = db->AddView(MakeView("mug", 1))->view_id;
  const int64_t b = db->AddView(MakeView("mug", 2))->view_id;
  ASSERT_FALSE(db->AddView(MakeView("mug", 2))->created);  // no log entry
  const int64_t c = db->AddView(MakeView("bowl", 3))->view_id;
  ASSERT_TRUE(db->DeleteView(c).ok());
  ASSERT_EQ(*db->DeleteObject("mug"), 2);
  EXPECT_EQ(*db->LatestSeq(), 6);

  auto changes = db->ChangesSince(0, 100);
  ASSERT_TRUE(changes.ok()) << changes.status();
  ASSERT_EQ(changes->size(), 6u);
  using K = Change::Kind;
  const std::vector<std::pair<K, int64_t>> want = {
      {K::kAddView, a},    {K::kAddView, b},    {K::kAddView, c},
      {K::kDeleteView, c}, {K::kDeleteView, a}, {K::kDeleteView, b}};
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ((*changes)[i].seq, static_cast<int64_t>(i + 1));
    EXPECT_EQ((*changes)[i].kind, want[i].first) << i;
    EXPECT_EQ((*changes)[i].view_id, want[i].second) << i;
    // Every view was deleted since: adds come without their view.
    EXPECT_FALSE((*changes)[i].view.has_value()) << i;
  }
  EXPECT_EQ((*changes)[4].object, "mug");
  auto tail = db->ChangesSince(4, 1);
  ASSERT_TRUE(tail.ok());
  ASSERT_EQ(tail->size(), 1u);
  EXPECT_EQ((*tail)[0].seq, 5);
  EXPECT_EQ(db->ChangesSince(0, 0).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(DatabaseTest, ChangesSinceCarriesTheFullView) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  const StoredView v = MakeView("mug", 4);
  const int64_t id = db->AddView(v)->view_id;
  auto changes = db->ChangesSince(0, 10);
  ASSERT_TRUE(changes.ok()) << changes.status();
  ASSERT_EQ(changes->size(), 1u);
  ASSERT_TRUE((*changes)[0].view.has_value());
  EXPECT_EQ((*changes)[0].view->id, id);
  ExpectSameView(v, *(*changes)[0].view, true);
}

TEST_F(DatabaseTest, ApplyChangeReplicatesIdsAndIsIdempotent) {
  auto writer = Database::Open(":memory:");
  ASSERT_TRUE(writer.ok());
  Database& w = **writer;
  const StoredView v1 = MakeView("mug", 5);
  ASSERT_TRUE(w.AddView(MakeView("junk", 9)).ok());
  ASSERT_TRUE(w.DeleteObject("junk").ok());  // ids 1 and seq 1,2 are gone
  const int64_t id1 = w.AddView(v1)->view_id;
  const int64_t id2 = w.AddView(MakeView("bowl", 6))->view_id;
  ASSERT_TRUE(w.DeleteView(id2).ok());
  auto changes = w.ChangesSince(0, 100);
  ASSERT_TRUE(changes.ok());
  ASSERT_EQ(changes->size(), 5u);

  auto replica = OpenOrDie();
  ASSERT_NE(replica, nullptr);
  for (const Change& c : *changes) {
    auto applied = replica->ApplyChange(c);
    ASSERT_TRUE(applied.ok()) << applied.status();
    EXPECT_TRUE(*applied) << c.seq;
  }
  for (const Change& c : *changes) {  // again: all no-ops
    auto applied = replica->ApplyChange(c);
    ASSERT_TRUE(applied.ok()) << applied.status();
    EXPECT_FALSE(*applied) << c.seq;
  }
  EXPECT_EQ(*replica->LatestSeq(), 5);
  EXPECT_EQ(*replica->ViewCount(), 1);
  EXPECT_EQ(*replica->ObjectCount(), 1);
  auto got = replica->GetView(id1, true);
  ASSERT_TRUE(got.ok() && got->has_value());
  ExpectSameView(v1, **got, true);
  // The replica's log mirrors the writer's seqs, so it can resume from it.
  auto mirrored = replica->ChangesSince(0, 100);
  ASSERT_TRUE(mirrored.ok());
  ASSERT_EQ(mirrored->size(), 5u);
  EXPECT_EQ((*mirrored)[2].view_id, id1);
  EXPECT_EQ((*mirrored)[2].seq, 3);

  // A later add that collides with a stored view id is refused, not merged.
  Change bad;
  bad.seq = 6;
  bad.kind = Change::Kind::kAddView;
  bad.view_id = id1;
  bad.object = "mug";
  bad.view = MakeView("mug", 7);
  bad.view->id = id1;
  EXPECT_EQ(replica->ApplyChange(bad).status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(*replica->LatestSeq(), 5);  // rolled back with it
  EXPECT_EQ(*replica->ViewCount(), 1);
}

// Derived entries (mugshotd's prepared-models snapshot) round-trip as
// bytes, and every change to the views drops them in its own transaction:
// AddView, AddViews, UpdateDescriptor, DeleteView, DeleteObject (through
// the cascade), a replica's ApplyChange, and another program's SQL. A
// repeated AddView (no new view) and a setting keep them.
TEST_F(DatabaseTest, DerivedEntriesRoundTripAndGoWithAnyChangeToTheViews) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  const std::string data("snap\0shot\xff", 10);
  auto put = [&] {
    ASSERT_TRUE(db->PutDerived("prepared_models", "views=1", data).ok());
    auto got = db->GetDerived("prepared_models");
    ASSERT_TRUE(got.ok() && got->has_value());
    EXPECT_EQ((*got)->key, "views=1");
    EXPECT_EQ((*got)->data, data);
  };
  auto present = [&] {
    auto got = db->GetDerived("prepared_models");
    EXPECT_TRUE(got.ok()) << got.status();
    return got.ok() && got->has_value();
  };
  EXPECT_FALSE(present());
  EXPECT_EQ(db->PutDerived("", "k", data).code(), StatusCode::kInvalidArgument);

  auto first = db->AddView(MakeView("mug", 1));
  ASSERT_TRUE(first.ok());
  put();
  ASSERT_TRUE(db->PutDerived("prepared_models", "views=2", "x").ok());
  EXPECT_EQ((*db->GetDerived("prepared_models"))->key, "views=2");  // replaced
  put();
  ASSERT_FALSE(db->AddView(MakeView("mug", 1))->created);  // a repeat
  ASSERT_TRUE(db->PutSetting("descriptor_settings", "x").ok());
  EXPECT_TRUE(present());

  auto second = db->AddView(MakeView("mug", 2));
  ASSERT_TRUE(second.ok());
  EXPECT_FALSE(present()) << "AddView";
  put();
  ASSERT_TRUE(db->AddViews({MakeView("bowl", 3)}).ok());
  EXPECT_FALSE(present()) << "AddViews";
  put();
  ASSERT_TRUE(
      db->UpdateDescriptor(first->view_id, MakeView("mug", 4).descriptor).ok());
  EXPECT_FALSE(present()) << "UpdateDescriptor";
  put();
  ASSERT_TRUE(db->DeleteView(second->view_id).ok());
  EXPECT_FALSE(present()) << "DeleteView";
  put();
  ASSERT_EQ(*db->DeleteObject("bowl"), 1);
  EXPECT_FALSE(present()) << "DeleteObject";
  put();
  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("UPDATE views SET height_m = 0.2"), SQLITE_OK);
  }
  EXPECT_FALSE(present()) << "another program's UPDATE";

  auto replica = Database::Open((dir_ / "replica.db").string());
  ASSERT_TRUE(replica.ok());
  ASSERT_TRUE((*replica)->PutDerived("prepared_models", "k", data).ok());
  auto changes = db->ChangesSince(0, 10);
  ASSERT_TRUE(changes.ok() && !changes->empty());
  ASSERT_TRUE((*replica)->ApplyChange(changes->front()).ok());
  EXPECT_FALSE((*(*replica)->GetDerived("prepared_models")).has_value())
      << "ApplyChange";
}

TEST_F(DatabaseTest, MigrationFromV1LogsExistingViews) {
  {  // a file as schema v1 left it, with two views and no change log
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
    const char* v1 = R"sql(
CREATE TABLE objects (id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE,
  created_ms INTEGER NOT NULL);
CREATE TABLE views (id INTEGER PRIMARY KEY AUTOINCREMENT,
  object_id INTEGER NOT NULL REFERENCES objects(id) ON DELETE CASCADE,
  content_hash TEXT NOT NULL, vfh BLOB NOT NULL, color BLOB NOT NULL,
  height_m REAL NOT NULL, major_m REAL NOT NULL, minor_m REAL NOT NULL,
  plane_known INTEGER NOT NULL, range_m REAL NOT NULL,
  num_points INTEGER NOT NULL, cluster BLOB NOT NULL,
  cluster_points INTEGER NOT NULL, cluster_quantum_m REAL NOT NULL,
  plane BLOB NOT NULL, metadata TEXT NOT NULL, created_ms INTEGER NOT NULL,
  UNIQUE (object_id, content_hash));
CREATE TABLE settings (key TEXT PRIMARY KEY, value TEXT NOT NULL);
INSERT INTO objects VALUES (1, 'mug', 5);
INSERT INTO views(id, object_id, content_hash, vfh, color, height_m, major_m,
  minor_m, plane_known, range_m, num_points, cluster, cluster_points,
  cluster_quantum_m, plane, metadata, created_ms)
  VALUES (7, 1, 'h7', zeroblob(1232), x'', 0.1, 0.1, 0.1, 0, 1, 10, x'00', 1,
          0.001, x'', '{}', 5),
         (9, 1, 'h9', zeroblob(1232), x'', 0.1, 0.1, 0.1, 0, 1, 10, x'00', 1,
          0.001, x'', '{}', 5);
PRAGMA user_version=1; PRAGMA application_id=1297434451;
)sql";
    ASSERT_EQ(sqlite3_exec(db, v1, nullptr, nullptr, nullptr), SQLITE_OK)
        << sqlite3_errmsg(db);
    sqlite3_close(db);
  }
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->LatestSeq(), 2);
  auto changes = db->ChangesSince(0, 10);
  ASSERT_TRUE(changes.ok()) << changes.status();
  ASSERT_EQ(changes->size(), 2u);
  EXPECT_EQ((*changes)[0].view_id, 7);
  EXPECT_EQ((*changes)[1].view_id, 9);
  ASSERT_TRUE((*changes)[1].view.has_value());
  EXPECT_EQ((*changes)[1].view->object, "mug");
}

// ------------------------------------------------------- AddViews (batch)

TEST_F(DatabaseTest, BatchEqualsTheSameSingleAddsInOrder) {
  auto batch_db = OpenOrDie();
  auto single_db = Database::Open((dir_ / "single.db").string());
  ASSERT_NE(batch_db, nullptr);
  ASSERT_TRUE(single_db.ok()) << single_db.status();
  // Both start with one stored view, which the batch repeats.
  ASSERT_TRUE(batch_db->AddView(MakeView("mug", 1)).ok());
  ASSERT_TRUE((*single_db)->AddView(MakeView("mug", 1)).ok());
  StoredView cup = MakeView("mug", 2);
  cup.object = "cup";  // same content hash, other object: a new view
  const std::vector<StoredView> views = {MakeView("mug", 2),
                                         MakeView("bowl", 3),
                                         MakeView("mug", 2),
                                         MakeView("mug", 1),
                                         cup,
                                         MakeView("mug", 4)};

  auto batch = batch_db->AddViews(views);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->size(), views.size());
  // The repeat inside the batch and the repeat of the stored view 1 are
  // duplicates carrying the first id; new ids grow in input order. (Exact
  // values are not asserted: an INSERT that hits ON CONFLICT DO NOTHING
  // still consumes an AUTOINCREMENT value, in both paths alike.)
  const std::vector<bool> want_created = {true, true, false, false, true, true};
  for (size_t i = 0; i < views.size(); ++i) {
    ASSERT_TRUE((*batch)[i].ok()) << i << ": " << (*batch)[i].status();
    EXPECT_EQ((*batch)[i]->created, want_created[i]) << i;
    auto single = (*single_db)->AddView(views[i]);
    ASSERT_TRUE(single.ok()) << single.status();
    EXPECT_EQ(single->view_id, (*batch)[i]->view_id) << i;
    EXPECT_EQ(single->created, (*batch)[i]->created) << i;
  }
  auto id = [&](size_t i) { return (*batch)[i]->view_id; };
  EXPECT_EQ(id(2), id(0));
  EXPECT_EQ(id(3), 1);
  EXPECT_GT(id(0), 1);
  EXPECT_GT(id(1), id(0));
  EXPECT_GT(id(4), id(1));
  EXPECT_GT(id(5), id(4));
  EXPECT_EQ(*batch_db->ViewCount(), 5);
  EXPECT_EQ(*batch_db->ObjectCount(), 3);

  // The change feed is the same: one add per created view, same seqs.
  auto batch_changes = batch_db->ChangesSince(0, 100);
  auto single_changes = (*single_db)->ChangesSince(0, 100);
  ASSERT_TRUE(batch_changes.ok()) << batch_changes.status();
  ASSERT_TRUE(single_changes.ok()) << single_changes.status();
  const std::vector<std::pair<int64_t, std::string>> want_log = {
      {1, "mug"},
      {id(0), "mug"},
      {id(1), "bowl"},
      {id(4), "cup"},
      {id(5), "mug"}};
  ASSERT_EQ(batch_changes->size(), want_log.size());
  ASSERT_EQ(single_changes->size(), want_log.size());
  for (size_t i = 0; i < want_log.size(); ++i) {
    const Change& b = (*batch_changes)[i];
    const Change& s = (*single_changes)[i];
    EXPECT_EQ(b.seq, static_cast<int64_t>(i + 1));
    EXPECT_EQ(b.seq, s.seq);
    EXPECT_EQ(b.kind, Change::Kind::kAddView);
    EXPECT_EQ(b.view_id, want_log[i].first) << i;
    EXPECT_EQ(b.view_id, s.view_id) << i;
    EXPECT_EQ(b.object, want_log[i].second) << i;
    ASSERT_TRUE(b.view.has_value()) << i;
    ASSERT_TRUE(s.view.has_value()) << i;
    ExpectSameView(*s.view, *b.view, true);
  }
  // And every stored view is the one that was sent.
  ExpectSameView(views[0], **batch_db->GetView(id(0), true), true);
  ExpectSameView(views[1], **batch_db->GetView(id(1), true), true);
  ExpectSameView(cup, **batch_db->GetView(id(4), true), true);
  ExpectSameView(views[5], **batch_db->GetView(id(5), true), true);
  EXPECT_TRUE(batch_db->IntegrityCheck().ok());
}

TEST_F(DatabaseTest, InvalidViewsInABatchFailAloneAndTheOthersAreStored) {
  {
    auto db = OpenOrDie();
    ASSERT_NE(db, nullptr);
    StoredView nan_vfh = MakeView("mug", 2);
    nan_vfh.descriptor.vfh[3] = std::numeric_limits<float>::quiet_NaN();
    StoredView bad_metadata = MakeView("mug", 4);
    bad_metadata.metadata["k"] = std::string("\xFF", 1);
    StoredView no_name = MakeView("", 5);
    auto batch = db->AddViews({MakeView("mug", 1), nan_vfh, MakeView("bowl", 3),
                               bad_metadata, no_name, MakeView("mug", 6)});
    ASSERT_TRUE(batch.ok()) << batch.status();
    ASSERT_EQ(batch->size(), 6u);
    for (size_t i : {1u, 3u, 4u}) {
      EXPECT_EQ((*batch)[i].status().code(), StatusCode::kInvalidArgument)
          << i << ": " << (*batch)[i].status();
    }
    const std::vector<std::pair<size_t, int64_t>> stored = {
        {0, 1}, {2, 2}, {5, 3}};
    for (const auto& [i, id] : stored) {
      ASSERT_TRUE((*batch)[i].ok()) << i << ": " << (*batch)[i].status();
      EXPECT_TRUE((*batch)[i]->created) << i;
      EXPECT_EQ((*batch)[i]->view_id, id) << i;
    }
    EXPECT_EQ(*db->LatestSeq(), 3);
  }
  // Committed: a fresh connection and the raw file see the three views.
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->ViewCount(), 3);
  EXPECT_EQ(*db->ObjectCount(), 2);
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM views"), 3);
  EXPECT_EQ(raw.QueryInt("SELECT COUNT(*) FROM changes"), 3);
}

TEST_F(DatabaseTest, EmptyOrAllInvalidBatchDoesNotTouchTheFile) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  // Another connection holds the write lock: a batch with nothing to store
  // must not wait for it (it never begins a transaction).
  RawDb raw(path_);
  ASSERT_EQ(raw.Exec("BEGIN IMMEDIATE"), SQLITE_OK);
  auto empty = db->AddViews({});
  ASSERT_TRUE(empty.ok()) << empty.status();
  EXPECT_TRUE(empty->empty());
  StoredView bad = MakeView("mug", 1);
  bad.plane.pop_back();
  auto invalid = db->AddViews({bad, bad});
  ASSERT_TRUE(invalid.ok()) << invalid.status();
  ASSERT_EQ(invalid->size(), 2u);
  EXPECT_EQ((*invalid)[0].status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*invalid)[1].status().code(), StatusCode::kInvalidArgument);
  ASSERT_EQ(raw.Exec("ROLLBACK"), SQLITE_OK);
  EXPECT_EQ(*db->ViewCount(), 0);
  EXPECT_EQ(*db->LatestSeq(), 0);
}

TEST_F(DatabaseTest, BatchThatCannotCommitStoresNothing) {
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  const std::vector<StoredView> views = {
      MakeView("mug", 1), MakeView("bowl", 2), MakeView("mug", 3)};
  RawDb raw(path_);
  ASSERT_EQ(raw.Exec("BEGIN IMMEDIATE"), SQLITE_OK);
  // Waits out the busy timeout (5 s): the whole batch is one transaction.
  auto busy = db->AddViews(views);
  EXPECT_EQ(busy.status().code(), StatusCode::kUnavailable) << busy.status();
  ASSERT_EQ(raw.Exec("ROLLBACK"), SQLITE_OK);
  EXPECT_EQ(*db->ViewCount(), 0);
  EXPECT_EQ(*db->LatestSeq(), 0);
  auto retry = db->AddViews(views);
  ASSERT_TRUE(retry.ok()) << retry.status();
  ASSERT_EQ(retry->size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    ASSERT_TRUE((*retry)[i].ok()) << (*retry)[i].status();
    EXPECT_EQ((*retry)[i]->view_id, static_cast<int64_t>(i + 1));
  }
}

TEST_F(DatabaseTest, AcknowledgedBatchSurvivesProcessCrash) {
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    auto db = Database::Open(path_);
    if (!db.ok()) _exit(2);
    auto r = (*db)->AddViews(
        {MakeView("survivor", 1), MakeView("survivor", 2), MakeView("pal", 3)});
    if (!r.ok() || r->size() != 3) _exit(3);
    for (const auto& one : *r) {
      if (!one.ok() || !one->created) _exit(4);
    }
    _exit(0);  // no destructor, no checkpoint
  }
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  ASSERT_TRUE(WIFEXITED(wstatus));
  ASSERT_EQ(WEXITSTATUS(wstatus), 0);
  auto db = OpenOrDie();
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->ViewCount(), 3);
  EXPECT_EQ(*db->LatestSeq(), 3);
  EXPECT_TRUE(db->IntegrityCheck().ok());
}

}  // namespace
}  // namespace mugshot::db
