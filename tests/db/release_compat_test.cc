// Files written by released versions of mugshot open in this one, with every
// view, setting and id they held. tests/db/golden/v1_release.db was written
// by the schema-v1 release's own code (golden/make_v1_release.cc says how),
// so a migration that only works on a retyped schema fails here.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "golden.h"
#include "expect_same_view.h"
#include "golden/v1_views.h"
#include "mugshot/db/database.h"

namespace mugshot::db {
namespace {

namespace fs = std::filesystem;

using v1_golden::MakeV1View;

class ReleaseCompatTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const fs::path golden = testing::GoldenPath("db/golden/v1_release.db");
    ASSERT_TRUE(fs::exists(golden)) << golden;
    dir_ = fs::temp_directory_path() /
           ("mugshot_release_compat_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "models.db").string();
    // A copy: opening migrates the file in place.
    fs::copy_file(golden, path_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
  std::string path_;
};

TEST_F(ReleaseCompatTest, V1ReleaseFileOpensWithEveryViewAndSetting) {
  auto db = Database::Open(path_);
  ASSERT_TRUE(db.ok()) << db.status();
  ASSERT_TRUE((*db)->IntegrityCheck().ok());

  auto setting = (*db)->GetSetting("descriptor_settings");
  ASSERT_TRUE(setting.ok() && setting->has_value()) << setting.status();
  EXPECT_EQ(**setting, "{\"vfh_bins\":308}");

  const std::vector<std::pair<int64_t, StoredView>> want = {
      {1, MakeV1View("mug", 1)}, {3, MakeV1View("bowl", 3)},
      {4, MakeV1View("mug", 4)}};
  for (const auto& [id, view] : want) {
    auto got = (*db)->GetView(id, /*with_blob=*/true);
    ASSERT_TRUE(got.ok() && got->has_value()) << id << ": " << got.status();
    SCOPED_TRACE("view " + std::to_string(id));
    ExpectSameView(view, **got, /*with_blob=*/true);
  }
  auto deleted = (*db)->GetView(2, true);
  ASSERT_TRUE(deleted.ok());
  EXPECT_FALSE(deleted->has_value()) << "view 2 was deleted by the release";
  EXPECT_EQ(*(*db)->ViewCount(), 3);
  EXPECT_EQ(*(*db)->ObjectCount(), 2);
}

TEST_F(ReleaseCompatTest, V1ReleaseViewsEnterTheChangeLogInIdOrder) {
  auto db = Database::Open(path_);
  ASSERT_TRUE(db.ok()) << db.status();
  auto changes = (*db)->ChangesSince(0, 10);
  ASSERT_TRUE(changes.ok()) << changes.status();
  ASSERT_EQ(changes->size(), 3u);
  const int64_t ids[] = {1, 3, 4};
  const char* objects[] = {"mug", "bowl", "mug"};
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ((*changes)[i].seq, static_cast<int64_t>(i + 1));
    EXPECT_EQ((*changes)[i].kind, Change::Kind::kAddView);
    EXPECT_EQ((*changes)[i].view_id, ids[i]);
    EXPECT_EQ((*changes)[i].object, objects[i]);
  }
}

TEST_F(ReleaseCompatTest, V1ReleaseContentHashesStillDeduplicate) {
  auto db = Database::Open(path_);
  ASSERT_TRUE(db.ok()) << db.status();
  // A new view continues after the release's highest id, never reusing the
  // deleted view 2's.
  auto fresh = (*db)->AddView(MakeV1View("cup", 7));
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_TRUE(fresh->created);
  EXPECT_EQ(fresh->view_id, 5);
  // The release derived each content hash; uploading the same view again
  // must find it, or every client re-uploading its training set would
  // double the database after an upgrade.
  auto again = (*db)->AddView(MakeV1View("mug", 4));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_FALSE(again->created);
  EXPECT_EQ(again->view_id, 4);
  EXPECT_EQ(*(*db)->ViewCount(), 4);
}

TEST_F(ReleaseCompatTest, MigratedFileReopensUnchanged) {
  {
    auto db = Database::Open(path_);
    ASSERT_TRUE(db.ok()) << db.status();
  }
  auto db = Database::Open(path_);
  ASSERT_TRUE(db.ok()) << db.status();
  EXPECT_EQ(*(*db)->LatestSeq(), 3) << "a second open must not log again";
  EXPECT_EQ(*(*db)->ViewCount(), 3);
}

}  // namespace
}  // namespace mugshot::db
