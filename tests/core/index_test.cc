#include "mugshot/core/index.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include "mugshot/core/descriptor.h"
#include "mugshot/core/metrics.h"
#include "random_histograms.h"

namespace mugshot {
namespace {

using testing::Hist;
using testing::Perturb;
using testing::RandomHistogram;

std::vector<Neighbor> BruteForce(const std::vector<Hist>& data,
                                 const std::vector<int64_t>& ids,
                                 const std::vector<bool>& alive,
                                 const Hist& q, std::size_t k, Metric m) {
  std::vector<Neighbor> all;
  for (std::size_t i = 0; i < data.size(); ++i) {
    if (!alive[i]) continue;
    all.push_back({ids[i], HistogramDistance(m, q.data(), data[i].data(),
                                             q.size())});
  }
  std::sort(all.begin(), all.end(), [](const Neighbor& a, const Neighbor& b) {
    return a.distance != b.distance ? a.distance < b.distance : a.id < b.id;
  });
  if (all.size() > k) all.resize(k);
  return all;
}

float Tol(float d) { return 1e-5f * std::max(1.0f, std::fabs(d)); }

// Equal up to float rounding: same distances, and same ids except where two
// neighbours are tied within rounding.
void ExpectSameNeighbors(const std::vector<Neighbor>& got,
                         const std::vector<Neighbor>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_NEAR(got[i].distance, want[i].distance, Tol(want[i].distance))
        << "rank " << i;
    if (got[i].id != want[i].id) {
      // Only acceptable for a near tie.
      bool tie = (i + 1 < want.size() &&
                  std::fabs(want[i + 1].distance - want[i].distance) <
                      Tol(want[i].distance)) ||
                 (i > 0 && std::fabs(want[i - 1].distance - want[i].distance) <
                               Tol(want[i].distance));
      EXPECT_TRUE(tie) << "rank " << i << ": got id " << got[i].id
                       << ", want " << want[i].id;
    }
  }
  for (std::size_t i = 1; i < got.size(); ++i) {
    EXPECT_LE(got[i - 1].distance, got[i].distance);
  }
}

TEST(VfhIndexTest, ExactSearchMatchesBruteForceForEveryMetricSizeAndK) {
  std::mt19937 rng(12345);
  for (std::size_t size : {std::size_t{0}, std::size_t{1}, std::size_t{100},
                           std::size_t{3000}}) {
    VfhIndex index(kVfhBins);
    std::vector<Hist> data;
    std::vector<int64_t> ids;
    for (std::size_t i = 0; i < size; ++i) {
      data.push_back(RandomHistogram(rng));
      ids.push_back(static_cast<int64_t>(1000 + 7 * i));
      ASSERT_TRUE(index.Add(ids.back(), data.back()).ok());
    }
    ASSERT_EQ(index.size(), size);
    std::vector<bool> alive(size, true);
    for (int qi = 0; qi < 3; ++qi) {
      // One query far from the data, one near a stored point.
      Hist q = (qi == 0 || size == 0)
                   ? RandomHistogram(rng)
                   : Perturb(data[rng() % size], rng, 0.3f);
      for (Metric m : kAllMetrics) {
        for (std::size_t k : {std::size_t{1}, std::size_t{10}, std::size_t{50}}) {
          SCOPED_TRACE(::testing::Message()
                       << "size=" << size << " metric=" << MetricName(m)
                       << " k=" << k << " query=" << qi);
          auto got = index.Search(q, k, m);
          ASSERT_TRUE(got.ok()) << got.status();
          EXPECT_EQ(got->size(), std::min(k, size));
          ExpectSameNeighbors(*got, BruteForce(data, ids, alive, q, k, m));
        }
      }
    }
  }
}

TEST(VfhIndexTest, EmptyIndexReturnsEmptyOk) {
  VfhIndex index(kVfhBins);
  std::mt19937 rng(7);
  auto r = index.Search(RandomHistogram(rng), 5, Metric::kChi2);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->empty());
  EXPECT_EQ(index.size(), 0u);
  EXPECT_EQ(index.dim(), kVfhBins);
}

void CheckApproximateRecall(const VfhIndex::Options& opt, const char* label,
                            double min_recall) {
  VfhIndex index(kVfhBins, opt);
  std::mt19937 rng(2024);
  // 50 "objects" x 100 views: clustered like real VFH data.
  std::vector<Hist> centers;
  for (int c = 0; c < 50; ++c) centers.push_back(RandomHistogram(rng));
  std::vector<Hist> data;
  std::vector<int64_t> ids;
  for (int i = 0; i < 5000; ++i) {
    data.push_back(Perturb(centers[i % 50], rng, 0.25f));
    ids.push_back(i);
    ASSERT_TRUE(index.Add(i, data.back()).ok());
  }
  std::vector<bool> alive(data.size(), true);
  for (Metric m : kAllMetrics) {
    std::size_t hits = 0, total = 0;
    for (int qi = 0; qi < 40; ++qi) {
      Hist q = Perturb(centers[(qi * 7) % 50], rng, 0.25f);
      auto got = index.Search(q, 10, m);
      ASSERT_TRUE(got.ok()) << got.status();
      auto want = BruteForce(data, ids, alive, q, 10, m);
      std::set<int64_t> want_ids;
      for (const auto& n : want) want_ids.insert(n.id);
      for (std::size_t i = 0; i < got->size(); ++i) {
        const auto& n = (*got)[i];
        // Reported distances are always our exact metric, sorted.
        EXPECT_NEAR(n.distance,
                    HistogramDistance(m, q.data(), data[n.id].data(), q.size()),
                    Tol(n.distance));
        if (i > 0) {
          EXPECT_LE((*got)[i - 1].distance, n.distance);
        }
        hits += want_ids.count(n.id);
      }
      total += want.size();
    }
    const double recall = double(hits) / double(total);
    std::printf("[figure] VfhIndex %s recall@10 metric=%s: %.3f (5000 "
                "points)\n",
                label, std::string(MetricName(m)).c_str(), recall);
    EXPECT_GE(recall, min_recall) << MetricName(m);
  }
}

TEST(VfhIndexTest, ApproximatePathHasHighRecallAndExactDistances) {
  VfhIndex::Options opt;
  opt.exact_search_max = 100;
  ASSERT_EQ(opt.approximate, VfhIndex::Options::Approximate::kClusters);
  CheckApproximateRecall(opt, "clusters (12 probes, rerank 64)", 0.99);
}

TEST(VfhIndexTest, KdTreePathHasHighRecallAndExactDistances) {
  VfhIndex::Options opt;
  opt.exact_search_max = 100;
  opt.approximate = VfhIndex::Options::Approximate::kKdTree;
  CheckApproximateRecall(opt, "FLANN kd-tree (4 trees, 512 checks)", 0.9);
}

// With every list probed and every candidate re-ranked, the clustered path
// must be exactly the brute force, also for rows added after the lists were
// built and after removals (dead rows stay listed).
TEST(VfhIndexTest, ClusteredPathProbingEverythingIsExact) {
  VfhIndex::Options opt;
  opt.exact_search_max = 50;
  opt.cluster_probes = 1 << 20;
  opt.rerank = 1 << 20;
  VfhIndex index(kVfhBins, opt);
  std::mt19937 rng(99);
  std::vector<Hist> centers;
  for (int c = 0; c < 10; ++c) centers.push_back(RandomHistogram(rng));
  std::vector<Hist> data;
  std::vector<int64_t> ids;
  auto add = [&](int count) {
    for (int i = 0; i < count; ++i) {
      data.push_back(Perturb(centers[data.size() % 10], rng, 0.3f));
      ids.push_back(static_cast<int64_t>(5 + 3 * data.size()));
      ASSERT_TRUE(index.Add(ids.back(), data.back()).ok());
    }
  };
  std::vector<bool> alive;
  auto check = [&](const char* phase) {
    alive.resize(data.size(), true);
    for (int qi = 0; qi < 6; ++qi) {
      Hist q = qi % 2 ? RandomHistogram(rng)
                      : Perturb(data[rng() % data.size()], rng, 0.2f);
      for (Metric m : kAllMetrics) {
        SCOPED_TRACE(::testing::Message() << phase << " metric="
                                          << MetricName(m) << " q=" << qi);
        auto got = index.Search(q, 10, m);
        ASSERT_TRUE(got.ok()) << got.status();
        ExpectSameNeighbors(*got, BruteForce(data, ids, alive, q, 10, m));
      }
    }
  };
  add(600);
  check("built");  // the first search builds both cluster spaces
  add(200);        // joins existing lists
  check("grown");
  for (std::size_t i = 0; i < data.size(); i += 5) {
    ASSERT_TRUE(index.Remove(ids[i]).ok());
    alive[i] = false;
  }
  check("removed");
}

// The lists a restart takes back (ExportLists -> ImportLists into an index
// of the same descriptors) give exactly the searches of the index that
// exported them, default probing included, where a fresh build after more
// adds and removes would not; a snapshot that does not fit is refused and
// changes nothing.
TEST(VfhIndexTest, ImportedListsSearchExactlyLikeTheExportingIndex) {
  VfhIndex::Options opt;
  opt.exact_search_max = 50;
  opt.cluster_probes = 2;  // approximate: the lists decide the answers
  std::mt19937 rng(4242);
  std::vector<Hist> centers;
  for (int c = 0; c < 12; ++c) centers.push_back(RandomHistogram(rng));
  std::vector<Hist> data;
  std::vector<int64_t> ids;
  for (int i = 0; i < 900; ++i) {
    data.push_back(Perturb(centers[i % 12], rng, 0.3f));
    ids.push_back(1000 + 7 * i);
  }
  VfhIndex original(kVfhBins, opt);
  EXPECT_FALSE(original.ExportLists().has_value());  // nothing built yet
  for (int i = 0; i < 700; ++i) ASSERT_TRUE(original.Add(ids[i], data[i]).ok());
  EXPECT_TRUE(original.NeedsLists());
  ASSERT_TRUE(original.Prepare().ok());
  EXPECT_FALSE(original.NeedsLists());
  // Rows added and removed after the build: the lists are no longer what a
  // build over the final rows would give.
  for (int i = 700; i < 900; ++i) {
    ASSERT_TRUE(original.Add(ids[i], data[i]).ok());
  }
  for (int i = 0; i < 900; i += 9) ASSERT_TRUE(original.Remove(ids[i]).ok());
  auto lists = original.ExportLists();
  ASSERT_TRUE(lists.has_value());
  EXPECT_EQ(lists->ids.size(), original.size());
  EXPECT_EQ(lists->centroids.size(), lists->sizes.size() * kVfhBins);

  // The restarted index: the surviving views, in id order.
  auto restarted = [&]() {
    auto index = std::make_unique<VfhIndex>(kVfhBins, opt);
    for (int i = 0; i < 900; ++i) {
      if (i % 9 != 0) EXPECT_TRUE(index->Add(ids[i], data[i]).ok());
    }
    return index;
  };
  auto imported = restarted();
  ASSERT_TRUE(imported->ImportLists(*lists).ok());
  EXPECT_FALSE(imported->NeedsLists());
  auto rebuilt = restarted();  // builds its own lists on first search
  int differs_from_rebuilt = 0;
  for (int qi = 0; qi < 30; ++qi) {
    const Hist q = Perturb(data[rng() % data.size()], rng, 0.25f);
    for (Metric m : kAllMetrics) {
      SCOPED_TRACE(::testing::Message()
                   << "metric=" << MetricName(m) << " q=" << qi);
      auto want = original.Search(q, 10, m);
      auto got = imported->Search(q, 10, m);
      auto fresh = rebuilt->Search(q, 10, m);
      ASSERT_TRUE(want.ok() && got.ok() && fresh.ok());
      ASSERT_EQ(got->size(), want->size());
      for (std::size_t i = 0; i < got->size(); ++i) {
        EXPECT_EQ((*got)[i].id, (*want)[i].id) << "rank " << i;
        EXPECT_EQ((*got)[i].distance, (*want)[i].distance) << "rank " << i;
      }
      bool same = fresh->size() == want->size();
      for (std::size_t i = 0; same && i < fresh->size(); ++i) {
        same = (*fresh)[i].id == (*want)[i].id;
      }
      differs_from_rebuilt += same ? 0 : 1;
    }
  }
  // Otherwise the comparison above would not show that the lists came over.
  EXPECT_GT(differs_from_rebuilt, 0);
  // Exporting again gives the same lists.
  auto again = imported->ExportLists();
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(again->sizes, lists->sizes);
  EXPECT_EQ(again->ids, lists->ids);
  EXPECT_EQ(again->centroids, lists->centroids);

  // Lists that do not fit: each refused with kInvalidArgument, and the
  // index keeps needing (then building) its own.
  auto fresh_index = restarted();
  auto expect_refused = [&](VfhIndex::Lists bad, const char* what) {
    SCOPED_TRACE(what);
    EXPECT_EQ(fresh_index->ImportLists(bad).code(),
              StatusCode::kInvalidArgument);
    EXPECT_TRUE(fresh_index->NeedsLists());
  };
  {
    VfhIndex::Lists bad = *lists;
    bad.ids[3] = 999999;  // not stored
    expect_refused(bad, "unknown id");
  }
  {
    VfhIndex::Lists bad = *lists;
    bad.ids[3] = bad.ids[4];  // one listed twice, one missing
    expect_refused(bad, "duplicate id");
  }
  {
    VfhIndex::Lists bad = *lists;
    bad.ids.pop_back();
    bad.sizes.back() -= 1;  // consistent, but a stored view is missing
    expect_refused(bad, "missing id");
  }
  {
    VfhIndex::Lists bad = *lists;
    bad.sizes[0] += 1;
    expect_refused(bad, "sizes do not add up");
  }
  {
    VfhIndex::Lists bad = *lists;
    bad.centroids.pop_back();
    expect_refused(bad, "short centroids");
  }
  {
    VfhIndex::Lists bad = *lists;
    bad.centroids[5] = std::numeric_limits<float>::quiet_NaN();
    expect_refused(bad, "NaN centroid");
  }
  {
    VfhIndex::Lists bad = *lists;
    bad.raw_centroids.resize(kVfhBins);
    expect_refused(bad, "raw centroids of one list");
  }
  expect_refused(VfhIndex::Lists{}, "no lists");
}

// Search with a filter: only accepted ids, exactly the filtered brute force
// on the exact path and on the clustered path probing everything; on the
// default clustered path the accepted rows lie far from the query (other
// "objects"), so it must probe beyond cluster_probes to find them.
TEST(VfhIndexTest, FilteredSearchReturnsOnlyAcceptedIds) {
  std::mt19937 rng(77);
  std::vector<Hist> centers;
  for (int c = 0; c < 20; ++c) centers.push_back(RandomHistogram(rng));
  std::vector<Hist> data;
  std::vector<int64_t> ids;
  for (int i = 0; i < 3000; ++i) {
    data.push_back(Perturb(centers[i % 20], rng, 0.25f));
    ids.push_back(i);
  }
  auto object_of = [](int64_t id) { return id % 20; };
  VfhIndex::Options exact_opt;  // 3000 <= exact_search_max: exact
  VfhIndex::Options all_opt;
  all_opt.exact_search_max = 50;
  all_opt.cluster_probes = 1 << 20;
  all_opt.rerank = 1 << 20;
  VfhIndex::Options default_opt;
  default_opt.exact_search_max = 50;
  VfhIndex exact(kVfhBins, exact_opt), all(kVfhBins, all_opt),
      approx(kVfhBins, default_opt);
  for (std::size_t i = 0; i < data.size(); ++i) {
    ASSERT_TRUE(exact.Add(ids[i], data[i]).ok());
    ASSERT_TRUE(all.Add(ids[i], data[i]).ok());
    ASSERT_TRUE(approx.Add(ids[i], data[i]).ok());
  }
  std::size_t found = 0, total = 0;
  for (int qi = 0; qi < 8; ++qi) {
    const int64_t own = qi % 20;
    Hist q = Perturb(centers[own], rng, 0.25f);
    // Every id but the query's own object, whose rows are all nearest.
    std::vector<bool> alive(data.size());
    for (std::size_t i = 0; i < data.size(); ++i) {
      alive[i] = object_of(ids[i]) != own;
    }
    const VfhIndex::Filter accept = [&](int64_t id) {
      return object_of(id) != own;
    };
    for (Metric m : {Metric::kChi2, Metric::kKL, Metric::kL2}) {
      SCOPED_TRACE(::testing::Message() << "metric=" << MetricName(m)
                                        << " q=" << qi);
      const auto want = BruteForce(data, ids, alive, q, 5, m);
      auto e = exact.Search(q, 5, m, accept);
      ASSERT_TRUE(e.ok()) << e.status();
      ExpectSameNeighbors(*e, want);
      auto a = all.Search(q, 5, m, accept);
      ASSERT_TRUE(a.ok()) << a.status();
      ExpectSameNeighbors(*a, want);
      auto p = approx.Search(q, 5, m, accept);
      ASSERT_TRUE(p.ok()) << p.status();
      ASSERT_EQ(p->size(), 5u);
      for (const Neighbor& n : *p) EXPECT_NE(object_of(n.id), own);
      std::set<int64_t> want_ids;
      for (const Neighbor& n : want) want_ids.insert(n.id);
      for (const Neighbor& n : *p) found += want_ids.count(n.id);
      total += want.size();
    }
  }
  // Nothing accepted: an empty result, not an error.
  auto none = approx.Search(data[0], 5, Metric::kChi2,
                            [](int64_t) { return false; });
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  const double recall = double(found) / double(total);
  std::printf("[figure] VfhIndex filtered clustered search recall@5: %.3f\n",
              recall);
  // Approximate by design (calibration's fallback for the nearest view of
  // another object); measured 0.85 on this data.
  EXPECT_GE(recall, 0.8);
}

TEST(VfhIndexTest, ReserveAndDescriptorRoundTrip) {
  std::mt19937 rng(5);
  VfhIndex index(kVfhBins);
  index.Reserve(100);
  std::vector<Hist> data;
  for (int i = 0; i < 150; ++i) {  // past the reservation: grows as usual
    data.push_back(RandomHistogram(rng));
    ASSERT_TRUE(index.Add(10 + i, data.back()).ok());
  }
  for (int i = 0; i < 150; i += 7) {
    auto d = index.Descriptor(10 + i);
    ASSERT_TRUE(d.ok()) << d.status();
    EXPECT_EQ(*d, data[i]);
  }
  EXPECT_EQ(index.Descriptor(9).status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(index.Remove(10).ok());
  EXPECT_EQ(index.Descriptor(10).status().code(), StatusCode::kNotFound);
}

TEST(VfhIndexTest, RejectsBadInput) {
  VfhIndex index(kVfhBins);
  std::mt19937 rng(1);
  Hist h = RandomHistogram(rng);
  ASSERT_TRUE(index.Add(5, h).ok());
  EXPECT_EQ(index.Add(5, RandomHistogram(rng)).code(),
            StatusCode::kAlreadyExists);
  EXPECT_EQ(index.Add(6, Hist(10, 0.1f)).code(), StatusCode::kInvalidArgument);
  Hist bad = h;
  bad[3] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(index.Add(7, bad).code(), StatusCode::kInvalidArgument);
  bad[3] = -0.1f;
  EXPECT_EQ(index.Add(8, bad).code(), StatusCode::kInvalidArgument);
  bad[3] = std::numeric_limits<float>::infinity();
  EXPECT_EQ(index.Add(9, bad).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(index.size(), 1u);

  EXPECT_EQ(index.Search(h, 0, Metric::kL1).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(index.Search(Hist(307, 0.0f), 1, Metric::kL1).status().code(),
            StatusCode::kInvalidArgument);
  Hist nan_q = h;
  nan_q[0] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(index.Search(nan_q, 1, Metric::kL1).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(index.Remove(42).code(), StatusCode::kNotFound);
}

void RemoveAndCheck(VfhIndex::Options opt, std::size_t n) {
  VfhIndex index(kVfhBins, opt);
  std::mt19937 rng(99);
  std::vector<Hist> centers;
  for (int c = 0; c < 20; ++c) centers.push_back(RandomHistogram(rng));
  std::vector<Hist> data;
  std::vector<int64_t> ids;
  for (std::size_t i = 0; i < n; ++i) {
    data.push_back(Perturb(centers[i % 20], rng, 0.2f));
    ids.push_back(static_cast<int64_t>(i));
    ASSERT_TRUE(index.Add(ids.back(), data.back()).ok());
  }
  std::vector<bool> alive(n, true);
  // Warm the trees so removal has to reach them, not only the scan.
  for (Metric m : kAllMetrics) ASSERT_TRUE(index.Search(data[0], 5, m).ok());
  // Remove every stored point's own nearest copy in rounds; 70% overall, so
  // compaction happens on the way.
  std::size_t removed = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (i % 10 < 7) {
      ASSERT_TRUE(index.Remove(ids[i]).ok());
      alive[i] = false;
      ++removed;
      EXPECT_EQ(index.Remove(ids[i]).code(), StatusCode::kNotFound);
    }
    if (i % 97 == 0) {
      for (Metric m : kAllMetrics) {
        // Searching with a removed point's own descriptor must not find it.
        auto r = index.Search(data[i], 10, m);
        ASSERT_TRUE(r.ok());
        for (const auto& nb : *r) {
          EXPECT_TRUE(alive[nb.id]) << "removed id " << nb.id << " returned";
        }
      }
    }
  }
  EXPECT_EQ(index.size(), n - removed);
  for (Metric m : kAllMetrics) {
    for (std::size_t i = 0; i < n; i += 53) {
      auto r = index.Search(data[i], 10, m);
      ASSERT_TRUE(r.ok());
      for (const auto& nb : *r) EXPECT_TRUE(alive[nb.id]);
      if (n - removed <= opt.exact_search_max) {
        ExpectSameNeighbors(*r, BruteForce(data, ids, alive, data[i], 10, m));
      }
    }
  }
  // Re-adding a removed id is allowed.
  ASSERT_TRUE(index.Add(ids[0], data[0]).ok());
  auto r = index.Search(data[0], 1, Metric::kL1);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->size(), 1u);
  EXPECT_EQ((*r)[0].id, ids[0]);
  EXPECT_NEAR((*r)[0].distance, 0.0f, 1e-6f);
}

TEST(VfhIndexTest, RemovedIdsAreNeverReturnedExact) {
  RemoveAndCheck(VfhIndex::Options(), 1000);
}

TEST(VfhIndexTest, RemovedIdsAreNeverReturnedApproximate) {
  VfhIndex::Options opt;
  opt.exact_search_max = 50;
  RemoveAndCheck(opt, 1500);
}

TEST(VfhIndexTest, RemovingEverythingEmptiesTheIndex) {
  VfhIndex index(kVfhBins);
  std::mt19937 rng(3);
  Hist h = RandomHistogram(rng);
  ASSERT_TRUE(index.Add(1, h).ok());
  ASSERT_TRUE(index.Remove(1).ok());
  EXPECT_EQ(index.size(), 0u);
  auto r = index.Search(h, 3, Metric::kKL);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->empty());
}

TEST(VfhIndexTest, ConcurrentReadersSeeValidResultsWhileAWriterAdds) {
  VfhIndex::Options opt;
  opt.exact_search_max = 200;  // both paths, and tree growth, get exercised
  VfhIndex index(kVfhBins, opt);
  std::mt19937 rng(555);
  constexpr int kN = 800;
  std::vector<Hist> data;
  std::vector<Hist> centers;
  for (int c = 0; c < 10; ++c) centers.push_back(RandomHistogram(rng));
  for (int i = 0; i < kN; ++i) data.push_back(Perturb(centers[i % 10], rng, 0.2f));
  std::atomic<int> added{0};
  std::atomic<bool> done{false};
  std::atomic<int> bad{0};
  std::atomic<int> searches{0};

  std::thread writer([&] {
    for (int i = 0; i < kN; ++i) {
      if (!index.Add(i, data[i]).ok()) ++bad;
      added.store(i + 1);
      if (i % 5 == 4 && !index.Remove(i - 2).ok()) ++bad;  // some churn
    }
    done = true;
  });
  std::vector<std::thread> readers;
  for (int t = 0; t < 3; ++t) {
    readers.emplace_back([&, t] {
      std::mt19937 r(100 + t);
      int iter = 0;
      while (!done.load() || iter < 5) {
        ++iter;
        const Metric m = kAllMetrics[r() % kAllMetrics.size()];
        const Hist& q = data[r() % kN];
        auto res = index.Search(q, 10, m);
        const int upper = added.load();  // ids added after the search began
        if (!res.ok()) {
          ++bad;
          continue;
        }
        ++searches;
        std::set<int64_t> seen;
        for (std::size_t i = 0; i < res->size(); ++i) {
          const auto& nb = (*res)[i];
          bool ok = nb.id >= 0 && nb.id < kN && seen.insert(nb.id).second;
          ok = ok && nb.id < upper + 1;
          if (ok) {
            const float d = HistogramDistance(m, q.data(), data[nb.id].data(),
                                              q.size());
            ok = std::fabs(d - nb.distance) <= Tol(d);
          }
          if (ok && i > 0) ok = (*res)[i - 1].distance <= nb.distance;
          if (!ok) ++bad;
        }
      }
    });
  }
  writer.join();
  for (auto& t : readers) t.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_GT(searches.load(), 0);
  EXPECT_EQ(index.size(), static_cast<std::size_t>(kN - kN / 5));
}

}  // namespace
}  // namespace mugshot
