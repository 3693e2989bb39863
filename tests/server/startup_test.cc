// LoadModels (server/startup.cc) against a real SQLite file: it reads on one
// thread and adds on another, in batches, and must fill the models exactly as
// one thread adding every row in database order would, and stop at a
// corrupt row with that row's id in the error. StartModels and
// SaveChangedPrepared: the prepared-models snapshot written at start-up and
// shutdown, and taken back by the next start.
#include "startup.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "mugshot/core/classifier.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/db/database.h"
#include "random_histograms.h"
#include "server_process.h"

namespace mugshot::server {
namespace {

// More views than two of LoadModels' batches, not a multiple of one.
constexpr int kViews = 1300;
const char* const kObjects[] = {"mug", "bowl", "cow_mug"};

std::unique_ptr<db::Database> MakeDatabase(const std::string& path, int n) {
  auto db_or = db::Database::Open(path);
  EXPECT_TRUE(db_or.ok()) << db_or.status().ToString();
  if (!db_or.ok()) return nullptr;
  std::unique_ptr<db::Database> db = std::move(db_or).value();
  std::mt19937 rng(20261217);
  std::vector<testing::Hist> centers;
  for (int o = 0; o < 3; ++o) centers.push_back(testing::RandomHistogram(rng));
  std::vector<db::StoredView> views;
  for (int i = 0; i < n; ++i) {
    const int o = i % 3;
    db::StoredView v;
    v.object = kObjects[o];
    v.descriptor.vfh = testing::Perturb(centers[o], rng, 0.2f);
    v.descriptor.geometry = {0.08f + 0.04f * o, 0.09f, 0.07f, true};
    v.descriptor.range_m = 0.9f;
    v.descriptor.num_points = 1000;
    v.content_hash = "view-" + std::to_string(i);
    views.push_back(std::move(v));
  }
  auto added = db->AddViews(views);
  EXPECT_TRUE(added.ok()) << added.status().ToString();
  return db;
}

// What LoadModels must equal: every row added in database order, here.
Status LoadSerially(db::Database& db, ModelSet& models) {
  Status error;
  Status s = db.ForEachView(false, [&](db::StoredView&& v) {
    if (!error.ok()) return;
    error = models.Add({v.id, std::move(v.object), std::move(v.descriptor)});
  });
  return s.ok() ? error : s;
}

TEST(LoadModelsTest, FillsTheModelsAsOneThreadAddingInOrderWould) {
  testing::TempDir tmp;
  auto db = MakeDatabase((tmp.path() / "m.db").string(), kViews);
  ASSERT_NE(db, nullptr);
  ModelSet loaded, serial;
  LoadReport report;
  ASSERT_TRUE(LoadModels(*db, loaded, &report).ok());
  const std::size_t count = report.loaded;
  EXPECT_EQ(count, static_cast<std::size_t>(kViews));
  EXPECT_EQ(loaded.size(), static_cast<std::size_t>(kViews));
  ASSERT_TRUE(LoadSerially(*db, serial).ok());
  EXPECT_EQ(loaded.Objects(), serial.Objects());
  // The calibration reads every view (ids, descriptors, objects): equal
  // snapshots mean the same views with the same content. (Their order is
  // not observable here: below exact_search_max every search breaks ties by
  // id; StopsAtACorruptRow... checks what was added before a bad row.)
  const ClassifyOptions options;
  ASSERT_TRUE(loaded.Prepare(options).ok());
  ASSERT_TRUE(serial.Prepare(options).ok());
  EXPECT_EQ(loaded.SavePrepared(), serial.SavePrepared());
}

TEST(LoadModelsTest, AnEmptyDatabaseLoadsNothing) {
  testing::TempDir tmp;
  auto db = MakeDatabase((tmp.path() / "e.db").string(), 0);
  ASSERT_NE(db, nullptr);
  ModelSet models;
  LoadReport report;
  report.loaded = 7;
  ASSERT_TRUE(LoadModels(*db, models, &report).ok());
  EXPECT_EQ(report.loaded, 0u);
  EXPECT_TRUE(report.skipped.empty());
  EXPECT_EQ(models.size(), 0u);
}

// Damages one stored row behind the database's back (the database
// validates what it stores; this is a damaged file).
void DamageRow(const std::string& path, const char* sql) {
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(raw, sql, nullptr, nullptr, nullptr), SQLITE_OK);
  EXPECT_EQ(sqlite3_changes(raw), 1);
  sqlite3_close(raw);
}

// `views` stored, one row damaged by `sql`, then LoadModels into *models.
void LoadDamaged(int views, const std::string& sql, ModelSet* models,
                 LoadReport* report, Status* status) {
  testing::TempDir tmp;
  const std::string path = (tmp.path() / "d.db").string();
  {
    auto db = MakeDatabase(path, views);
    ASSERT_NE(db, nullptr);
  }
  ASSERT_NO_FATAL_FAILURE(DamageRow(path, sql.c_str()));
  auto db_or = db::Database::Open(path);
  ASSERT_TRUE(db_or.ok());
  *status = LoadModels(**db_or, *models, report);
}

// A row the models refuse (a negative bin) at `bad` of `views`: the load
// skips it, names it, and holds every other view.
void ExpectSkipsNegativeBin(int views, int bad) {
  ModelSet models;
  LoadReport report;
  Status s;
  ASSERT_NO_FATAL_FAILURE(LoadDamaged(
      views,
      "UPDATE views SET vfh = X'000080BF' || substr(vfh, 5) WHERE id = " +
          std::to_string(bad),
      &models, &report, &s));
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(report.skipped.size(), 1u);
  EXPECT_EQ(report.skipped[0].id, bad);
  EXPECT_EQ(report.skipped[0].reason.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(report.loaded, static_cast<std::size_t>(views - 1));
  EXPECT_EQ(models.size(), static_cast<std::size_t>(views - 1));
}

TEST(LoadModelsTest, SkipsARowTheModelsRefuseAndNamesIt) {
  ExpectSkipsNegativeBin(kViews, 700);
}

// More rows than the queue holds, the bad one in the first batch: the rest
// of a long load still arrives.
TEST(LoadModelsTest, ASkipInTheFirstBatchLoadsEveryLaterBatch) {
  ExpectSkipsNegativeBin(5300, 100);
}

// An object stored under the name Classify reserves (older versions accepted
// it): its views are skipped, the other objects' served.
TEST(LoadModelsTest, AReservedNameIsSkippedNotFatal) {
  ModelSet models;
  LoadReport report;
  Status s;
  ASSERT_NO_FATAL_FAILURE(LoadDamaged(
      kViews, "UPDATE objects SET name = 'unknown' WHERE name = 'bowl'",
      &models, &report, &s));
  ASSERT_TRUE(s.ok()) << s.ToString();
  const std::size_t bowls = kViews / 3;  // views 2, 5, 8, ...: i % 3 == 1
  ASSERT_EQ(report.skipped.size(), bowls);
  for (const SkippedView& v : report.skipped) {
    EXPECT_EQ(v.object, "unknown");
    EXPECT_EQ(v.id % 3, 2) << v.id;
  }
  EXPECT_EQ(report.loaded, kViews - bowls);
  EXPECT_EQ(models.size(), kViews - bowls);
}

// A row the database cannot read (a VFH blob of the wrong length): the
// reader's error is returned, after the views before it were added.
TEST(LoadModelsTest, AnUnreadableRowIsDataLoss) {
  ModelSet models;
  LoadReport report;
  Status s;
  ASSERT_NO_FATAL_FAILURE(LoadDamaged(
      kViews, "UPDATE views SET vfh = substr(vfh, 5) WHERE id = 300", &models,
      &report, &s));
  EXPECT_EQ(s.code(), StatusCode::kDataLoss) << s.ToString();
  EXPECT_NE(s.message().find("view 300"), std::string::npos) << s.message();
  EXPECT_EQ(report.loaded, 299u);
}

// A database of n views whose descriptor settings are this build's, as
// mugshotd leaves it: what StartModels accepts without --reindex.
std::unique_ptr<db::Database> MakeServedDatabase(const std::string& path,
                                                 int n) {
  auto db = MakeDatabase(path, n);
  if (db == nullptr) return nullptr;
  EXPECT_TRUE(
      db->PutSetting(kDescriptorSettingsKey, DescriptorOptions().Fingerprint())
          .ok());
  return db;
}

// The first start prepares the models and stores their snapshot under the
// views' key; the next start's load takes that snapshot back whole.
TEST(StartModelsTest, SavesTheSnapshotTheNextStartRestores) {
  testing::TempDir tmp;
  auto db = MakeServedDatabase((tmp.path() / "s.db").string(), kViews);
  ASSERT_NE(db, nullptr);
  const DescriptorOptions descriptors;
  const ClassifyOptions classify;
  ModelSet first;
  std::optional<std::string> key;
  const Status s = StartModels(*db, descriptors, classify, false, first, &key);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(first.size(), static_cast<std::size_t>(kViews));
  EXPECT_TRUE(first.IsPrepared(classify));
  auto want = PreparedKey(*db, descriptors);
  ASSERT_TRUE(want.ok());
  ASSERT_TRUE(key.has_value());
  EXPECT_EQ(*key, *want);
  auto entry = db->GetDerived(kPreparedEntry);
  ASSERT_TRUE(entry.ok());
  ASSERT_TRUE(entry->has_value());
  EXPECT_EQ((*entry)->key, *key);
  EXPECT_EQ((*entry)->data, first.SavePrepared());

  ModelSet second;
  LoadReport report;
  ASSERT_TRUE(LoadModels(*db, second, &report).ok());
  ASSERT_FALSE(second.IsPrepared(classify));
  RestorePrepared(*db, second, *key);
  EXPECT_TRUE(second.IsPrepared(classify));
}

// Stored views without descriptor settings: the start is refused, nothing
// is loaded and no key is returned.
TEST(StartModelsTest, RefusesViewsWithoutDescriptorSettings) {
  testing::TempDir tmp;
  auto db = MakeDatabase((tmp.path() / "n.db").string(), 10);
  ASSERT_NE(db, nullptr);
  ModelSet models;
  std::optional<std::string> key = "stale";
  const Status s = StartModels(*db, DescriptorOptions(), ClassifyOptions(),
                               false, models, &key);
  EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition) << s.ToString();
  EXPECT_EQ(models.size(), 0u);
  EXPECT_FALSE(key.has_value());
}

// At shutdown the snapshot is written only when the views changed since the
// start (or their key could not be read then), under the views' new key.
TEST(StartModelsTest, SaveChangedPreparedWritesOnlyForChangedViews) {
  testing::TempDir tmp;
  auto db = MakeServedDatabase((tmp.path() / "c.db").string(), 100);
  ASSERT_NE(db, nullptr);
  const DescriptorOptions descriptors;
  ModelSet models;
  std::optional<std::string> key;
  ASSERT_TRUE(
      StartModels(*db, descriptors, ClassifyOptions(), false, models, &key)
          .ok());
  ASSERT_TRUE(key.has_value());
  auto stored_key = [&db]() -> std::string {
    auto entry = db->GetDerived(kPreparedEntry);
    EXPECT_TRUE(entry.ok());
    return entry.ok() && entry->has_value() ? (*entry)->key : "";
  };

  // Unchanged views: the stored entry (here a marker) stays.
  ASSERT_TRUE(db->PutDerived(kPreparedEntry, "marker", "").ok());
  SaveChangedPrepared(*db, models, descriptors, key);
  EXPECT_EQ(stored_key(), "marker");
  // No key at the start: saved under the views' key.
  SaveChangedPrepared(*db, models, descriptors, std::nullopt);
  EXPECT_EQ(stored_key(), *key);

  // A view deleted while serving: saved under the new key.
  ASSERT_TRUE(db->DeleteView(1).ok());
  ASSERT_TRUE(models.RemoveView(1).ok());
  SaveChangedPrepared(*db, models, descriptors, key);
  auto changed = PreparedKey(*db, descriptors);
  ASSERT_TRUE(changed.ok());
  EXPECT_NE(*changed, *key);
  EXPECT_EQ(stored_key(), *changed);
}

}  // namespace
}  // namespace mugshot::server
