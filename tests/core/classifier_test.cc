#include "mugshot/core/classifier.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/core/metrics.h"
#include "parallel.h"
#include "random_histograms.h"

namespace mugshot {
namespace {

using testing::Hist;
using testing::Perturb;
using testing::RandomHistogram;

// 3 blocks x 16 bins, each a noisy bump at the given bin.
Hist ColorHist(std::mt19937& rng, float r, float g, float b) {
  constexpr int kBins = 16;
  std::normal_distribution<float> jitter(0.0f, 0.4f);
  Hist h(3 * kBins);
  const float centers[3] = {r, g, b};
  for (int blk = 0; blk < 3; ++blk) {
    const float c = centers[blk] + jitter(rng);
    double sum = 0.0;
    for (int i = 0; i < kBins; ++i) {
      const float d = (i - c) / 1.2f;
      h[blk * kBins + i] = std::exp(-0.5f * d * d) + 1e-4f;
      sum += h[blk * kBins + i];
    }
    for (int i = 0; i < kBins; ++i) h[blk * kBins + i] /= sum;
  }
  return h;
}

struct ObjectSpec {
  std::string name;
  int family;  // index of the VFH centre
  float height_mm, major_mm, minor_mm;
  float r, g, b;  // colour bump positions (bins)
};

// Objects built to be confusable: the three mugs share one VFH distribution
// and colour and differ only in size; the two robot mugs share VFH and size
// and differ only in colour.
std::vector<ObjectSpec> Specs() {
  return {
      {"mug_small", 0, 80, 110, 80, 14, 14, 14},
      {"mug_medium", 0, 100, 120, 85, 14, 14, 14},
      {"mug_large", 0, 120, 130, 90, 14, 14, 14},
      {"robot_white", 1, 95, 125, 82, 14, 14, 14},
      {"robot_red", 1, 95, 125, 82, 13, 2, 2},
  };
}

class Generator {
 public:
  explicit Generator(uint32_t seed) : rng_(seed) {
    for (int f = 0; f < 3; ++f) centers_.push_back(RandomHistogram(rng_));
  }
  ViewDescriptor View(const ObjectSpec& s) {
    std::normal_distribution<float> hn(0.0f, 1.5f);  // height: steady
    std::normal_distribution<float> en(0.0f, 4.0f);  // extents: yaw, occlusion
    std::uniform_real_distribution<float> range(0.7f, 1.3f);
    ViewDescriptor d;
    d.vfh = Perturb(centers_[s.family], rng_, 0.25f);
    d.geometry.height_m = (s.height_mm + hn(rng_)) / 1000.0f;
    float a = (s.major_mm + en(rng_)) / 1000.0f;
    float b = (s.minor_mm + en(rng_)) / 1000.0f;
    d.geometry.major_m = std::max(a, b);
    d.geometry.minor_m = std::min(a, b);
    d.geometry.plane_known = true;
    d.color = ColorHist(rng_, s.r, s.g, s.b);
    d.range_m = range(rng_);
    d.num_points = 2000;
    return d;
  }
  const Hist& center(int f) const { return centers_[f]; }
  std::mt19937& rng() { return rng_; }

 private:
  std::mt19937 rng_;
  std::vector<Hist> centers_;
};

void Fill(ModelSet* set, Generator* gen, int views_per_object,
          int64_t first_id = 1) {
  int64_t id = first_id;
  for (const auto& s : Specs()) {
    for (int v = 0; v < views_per_object; ++v) {
      ASSERT_TRUE(set->Add({id++, s.name, gen->View(s)}).ok());
    }
  }
}

double Accuracy(const ModelSet& set, Generator* gen, Stages stages,
                int queries_per_object, std::map<std::string, int>* correct) {
  int ok = 0, total = 0;
  ClassifyOptions opt;
  opt.stages = stages;
  opt.allow_unknown = false;
  for (const auto& s : Specs()) {
    for (int q = 0; q < queries_per_object; ++q) {
      auto r = set.Classify(gen->View(s), opt);
      EXPECT_TRUE(r.ok()) << r.status();
      if (!r.ok()) continue;
      ++total;
      if (r->label == s.name) {
        ++ok;
        if (correct) ++(*correct)[s.name];
      }
    }
  }
  return total ? double(ok) / total : 0.0;
}

TEST(ClassifierTest, StagesNamesRoundTrip) {
  for (Stages s :
       {Stages::kVfh, Stages::kVfhGeometry, Stages::kVfhGeometryColor}) {
    EXPECT_EQ(ParseStages(StagesName(s)), s);
  }
  EXPECT_STREQ(StagesName(Stages::kVfhGeometry), "vfh+geometry");
  EXPECT_EQ(ParseStages("ALL"), Stages::kVfhGeometryColor);
  EXPECT_EQ(ParseStages("geometry"), std::nullopt);
}

TEST(ClassifierTest, EachStageResolvesTheConfusionItWasBuiltFor) {
  ModelSet set;
  Generator gen(42);
  Fill(&set, &gen, 12);
  std::map<std::string, int> c_vfh, c_geo, c_col;
  const int kQ = 20;
  const double a_vfh = Accuracy(set, &gen, Stages::kVfh, kQ, &c_vfh);
  const double a_geo = Accuracy(set, &gen, Stages::kVfhGeometry, kQ, &c_geo);
  const double a_col =
      Accuracy(set, &gen, Stages::kVfhGeometryColor, kQ, &c_col);
  std::printf("[figure] synthetic confusable objects: vfh=%.2f "
              "vfh+geometry=%.2f vfh+geometry+color=%.2f\n",
              a_vfh, a_geo, a_col);
  EXPECT_LT(a_vfh, a_geo);
  EXPECT_LT(a_geo, a_col);
  EXPECT_GE(a_col, 0.95);
  // VFH alone cannot tell the mugs apart (chance among 3 is 1/3) nor the
  // robot mugs (1/2); geometry fixes the mugs only.
  EXPECT_LE(a_vfh, 0.65);
  for (const char* mug : {"mug_small", "mug_medium", "mug_large"}) {
    EXPECT_GE(c_geo[mug], kQ - 1) << mug;
  }
  EXPECT_LE(c_geo["robot_white"] + c_geo["robot_red"], 2 * kQ * 0.8);
  EXPECT_GE(c_col["robot_white"] + c_col["robot_red"], 2 * kQ - 2);
}

TEST(ClassifierTest, CandidateFieldsAreFilled) {
  ModelSet set;
  Generator gen(7);
  Fill(&set, &gen, 6);
  ViewDescriptor q = gen.View(Specs()[1]);  // mug_medium
  ClassifyOptions opt;
  opt.k = 8;
  auto r = set.Classify(q, opt);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->candidates.size(), 8u);
  EXPECT_EQ(r->label, "mug_medium");
  EXPECT_EQ(r->best_label, "mug_medium");
  EXPECT_TRUE(r->unknown_reason.empty());
  EXPECT_GE(r->confidence, 0.0f);
  EXPECT_LE(r->confidence, 1.0f);
  EXPECT_EQ(r->candidates.front().label, r->label);
  for (std::size_t i = 0; i < r->candidates.size(); ++i) {
    const Candidate& c = r->candidates[i];
    if (i > 0) {
      EXPECT_LE(r->candidates[i - 1].score, c.score);
    }
    EXPECT_GT(c.view_id, 0);
    EXPECT_FALSE(c.label.empty());
    EXPECT_GT(c.vfh_distance, 0.0f);
    EXPECT_GE(c.geometry_distance, 0.0f);
    EXPECT_GT(c.color_distance, 0.0f);
    EXPECT_GT(c.score, 0.0f);
    // The mugs differ by 20 mm steps in height: the sign says which.
    if (c.label == "mug_small") {
      EXPECT_NEAR(c.height_diff_mm, 20.0f, 8.0f);
    }
    if (c.label == "mug_large") {
      EXPECT_NEAR(c.height_diff_mm, -20.0f, 8.0f);
    }
  }
  // Without the geometry stage the geometry fields stay zero.
  opt.stages = Stages::kVfh;
  auto v = set.Classify(q, opt);
  ASSERT_TRUE(v.ok());
  for (const Candidate& c : v->candidates) {
    EXPECT_EQ(c.height_diff_mm, 0.0f);
    EXPECT_EQ(c.geometry_distance, 0.0f);
    EXPECT_EQ(c.color_distance, 0.0f);
  }
}

TEST(ClassifierTest, FarObjectIsUnknownWithReason) {
  ModelSet set;
  Generator gen(3);
  Fill(&set, &gen, 10);
  // A VFH from an unseen shape family.
  ViewDescriptor far = gen.View(Specs()[0]);
  far.vfh = Perturb(gen.center(2), gen.rng(), 0.25f);
  for (Stages st :
       {Stages::kVfh, Stages::kVfhGeometry, Stages::kVfhGeometryColor}) {
    ClassifyOptions opt;
    opt.stages = st;
    auto r = set.Classify(far, opt);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->label, kUnknownLabel) << StagesName(st);
    EXPECT_FALSE(r->best_label.empty());
    EXPECT_NE(r->best_label, kUnknownLabel);
    EXPECT_EQ(r->unknown_reason.rfind("vfh distance", 0), 0u)
        << r->unknown_reason;
    opt.allow_unknown = false;
    auto forced = set.Classify(far, opt);
    ASSERT_TRUE(forced.ok());
    EXPECT_EQ(forced->label, r->best_label);
  }
}

TEST(ClassifierTest, RightShapeWrongSizeIsUnknownOnlyWithGeometry) {
  ModelSet set;
  Generator gen(5);
  Fill(&set, &gen, 10);
  ObjectSpec giant = Specs()[1];
  giant.height_mm = 200;  // a mug twice as tall as any stored one
  ViewDescriptor q = gen.View(giant);
  ClassifyOptions opt;
  opt.stages = Stages::kVfh;
  auto v = set.Classify(q, opt);
  ASSERT_TRUE(v.ok());
  EXPECT_NE(v->label, kUnknownLabel) << v->unknown_reason;
  opt.stages = Stages::kVfhGeometry;
  auto g = set.Classify(q, opt);
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(g->label, kUnknownLabel);
  EXPECT_EQ(g->best_label, "mug_large");
  EXPECT_NE(g->unknown_reason.find("height differs by"), std::string::npos)
      << g->unknown_reason;
}

TEST(ClassifierTest, KnownViewsAreNotRejected) {
  ModelSet set;
  Generator gen(11);
  Fill(&set, &gen, 12);
  ClassifyOptions opt;  // defaults: chi2, all stages, unknown allowed
  // Held-in: every stored view classifies as itself.
  Generator replay(11);
  int64_t id = 1;
  for (const auto& s : Specs()) {
    for (int v = 0; v < 12; ++v, ++id) {
      auto r = set.Classify(replay.View(s), opt);
      ASSERT_TRUE(r.ok());
      EXPECT_EQ(r->label, s.name) << r->unknown_reason;
      EXPECT_EQ(r->candidates.front().view_id, id);
    }
  }
  // New views of known objects: rarely rejected.
  int accepted = 0, total = 0;
  for (const auto& s : Specs()) {
    for (int q = 0; q < 20; ++q, ++total) {
      auto r = set.Classify(gen.View(s), opt);
      ASSERT_TRUE(r.ok());
      if (r->label != kUnknownLabel) ++accepted;
    }
  }
  const double rate = double(accepted) / total;
  std::printf("[figure] synthetic new views of known objects accepted: %.2f "
              "(%d/%d)\n", rate, accepted, total);
  EXPECT_GE(rate, 0.9);
}

// The spread in a candidate's sigma is 1.4826 x b_n x the median absolute
// deviation of its object's stored values (b_5 = 1.206, b_4 = 1.363, the
// small-sample corrections): heights {100, 102, 104, 110, 200}
// mm have median 104 and absolute deviations {4, 2, 0, 6, 96}, MAD 4 (their
// standard deviation would be 43 mm); without the 110 mm view, {100, 102,
// 104, 200} have median 103, deviations {3, 1, 1, 97}, MAD 2. At 0.4 m each
// side's depth noise is 1.2 mm; major and minor are equal in every view
// (spread 0) and in the query (diff 0), so d_geo = sqrt(2 (dh / sigma)^2 / 4).
TEST(ClassifierTest, GeometrySigmaUsesTheRobustSpreadOfTheObject) {
  for (const bool remove_one : {false, true}) {
    ModelSet set;
    std::mt19937 rng(21);
    const float heights[] = {100, 102, 104, 110, 200};
    int64_t id = 1;
    for (float h : heights) {
      ViewDescriptor d;
      d.vfh = RandomHistogram(rng);
      d.geometry = {h / 1000.0f, 0.12f, 0.08f, true};
      d.range_m = 0.4f;
      d.num_points = 1000;
      ASSERT_TRUE(set.Add({id++, "obj", d}).ok());
    }
    if (remove_one) {
      ASSERT_TRUE(set.RemoveView(4).ok());
    }
    const float mad = remove_one ? 2.0f : 4.0f;
    const float b = remove_one ? 1.363f : 1.206f;
    ViewDescriptor q;
    q.vfh = RandomHistogram(rng);
    q.geometry = {0.110f, 0.12f, 0.08f, true};
    q.range_m = 0.4f;
    q.num_points = 1000;
    ClassifyOptions opt;
    opt.stages = Stages::kVfhGeometry;
    opt.allow_unknown = false;
    auto r = set.Classify(q, opt);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->candidates.size(), remove_one ? 4u : 5u);
    const float spread = 1.4826f * b * mad;
    const float var = 1.2f * 1.2f + 1.2f * 1.2f + spread * spread;
    for (const Candidate& c : r->candidates) {
      EXPECT_FLOAT_EQ(c.major_diff_mm, 0.0f);
      const float dh = c.height_diff_mm;
      EXPECT_NEAR(c.geometry_distance, std::sqrt(2.0f * dh * dh / var / 4.0f),
                  1e-4f)
          << "view " << c.view_id << " remove_one " << remove_one;
    }
  }
}

// A training view of something else filed under an object (vfh-kitchen has
// two: a box next to a glass and next to a bowl) must not widen that
// object's tolerance so far that a smaller object's views fit it. Here two
// 160 mm views join mug_medium's twelve 100 mm ones; mug_small (80 mm) and
// mug_medium share VFH and colour, so only height tells them apart.
TEST(ClassifierTest, AFewMislabelledViewsDoNotWidenAnObjectsHeightTolerance) {
  ModelSet set;
  Generator gen(17);
  Fill(&set, &gen, 12);
  ObjectSpec box = Specs()[1];  // mug_medium's shape and colour
  box.height_mm = 160;
  for (int64_t id = 1000; id < 1002; ++id) {
    ASSERT_TRUE(set.Add({id, "mug_medium", gen.View(box)}).ok());
  }
  ClassifyOptions opt;
  opt.stages = Stages::kVfhGeometry;
  opt.allow_unknown = false;
  opt.k = 60;  // every stored view is a candidate, mug_medium's too
  int small_right = 0;
  constexpr int kQ = 20;
  for (int q = 0; q < kQ; ++q) {
    auto r = set.Classify(gen.View(Specs()[0]), opt);
    ASSERT_TRUE(r.ok()) << r.status();
    if (r->label == "mug_small") ++small_right;
    // 20 mm below every regular mug_medium view: outside its tolerance
    // (noise 1.6-2.7 mm a side, spread ~2 mm), whatever the two boxes do;
    // with their 160 mm in a standard deviation it was ~1 sigma.
    int checked = 0;
    for (const Candidate& c : r->candidates) {
      if (c.label == "mug_medium" && c.view_id < 1000) {
        EXPECT_GT(c.geometry_distance, 2.0f) << c.height_diff_mm;
        ++checked;
      }
    }
    EXPECT_GT(checked, 0);
  }
  EXPECT_GE(small_right, kQ - 1);
}

// The rejection thresholds come from classifying the stored views against
// each other; a mislabelled view is tens of sigma from its object by the
// robust spread, and were it counted it alone would set the geometry
// threshold (the 99th percentile of 61 views interpolates between the two
// largest). A mug 20 mm taller than any real one must stay unknown.
TEST(ClassifierTest, AMislabelledViewDoesNotLoosenTheUnknownThresholds) {
  ModelSet set;
  Generator gen(19);
  Fill(&set, &gen, 12);
  ObjectSpec box = Specs()[1];
  box.height_mm = 170;
  ASSERT_TRUE(set.Add({1000, "mug_medium", gen.View(box)}).ok());
  ObjectSpec tall = Specs()[2];  // mug_large, 120 mm
  tall.height_mm = 140;
  ClassifyOptions opt;
  opt.stages = Stages::kVfhGeometry;
  int unknown = 0;
  constexpr int kQ = 10;
  for (int q = 0; q < kQ; ++q) {
    auto r = set.Classify(gen.View(tall), opt);
    ASSERT_TRUE(r.ok()) << r.status();
    if (r->label == kUnknownLabel) {
      ++unknown;
      EXPECT_EQ(r->unknown_reason.rfind("height differs by", 0), 0u)
          << r->unknown_reason;
    }
  }
  EXPECT_EQ(unknown, kQ);
  // ... while new views of the real objects are still accepted.
  int accepted = 0, total = 0;
  for (const auto& s : Specs()) {
    for (int q = 0; q < 10; ++q, ++total) {
      auto r = set.Classify(gen.View(s), opt);
      ASSERT_TRUE(r.ok());
      if (r->label != kUnknownLabel) ++accepted;
    }
  }
  EXPECT_GE(accepted, total * 9 / 10);
}

TEST(ClassifierTest, ErrorsAndBookkeeping) {
  ModelSet set;
  Generator gen(13);
  ViewDescriptor q = gen.View(Specs()[0]);
  EXPECT_EQ(set.Classify(q, ClassifyOptions()).status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(set.Add({1, "", q}).code(), StatusCode::kInvalidArgument);
  ViewDescriptor bad = q;
  bad.vfh.resize(10);
  EXPECT_EQ(set.Add({1, "x", bad}).code(), StatusCode::kInvalidArgument);
  bad = q;
  bad.geometry.height_m = std::nanf("");
  EXPECT_EQ(set.Add({1, "x", bad}).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(set.Add({1, "x", q}).ok());
  EXPECT_EQ(set.Add({1, "y", q}).code(), StatusCode::kAlreadyExists);
  // A single view still classifies (no leave-one-out data: no rejection).
  auto one = set.Classify(gen.View(Specs()[3]), ClassifyOptions());
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(one->label, "x");
  ClassifyOptions k0;
  k0.k = 0;
  EXPECT_EQ(set.Classify(q, k0).status().code(), StatusCode::kInvalidArgument);
  bad = q;
  bad.vfh[0] = -1.0f;
  EXPECT_EQ(set.Classify(bad, ClassifyOptions()).status().code(),
            StatusCode::kInvalidArgument);

  Fill(&set, &gen, 4, 100);
  EXPECT_EQ(set.size(), 21u);
  EXPECT_EQ(set.Objects().size(), 6u);
  EXPECT_EQ(set.RemoveView(1).code(), StatusCode::kOk);
  EXPECT_EQ(set.RemoveView(1).code(), StatusCode::kNotFound);
  EXPECT_EQ(set.Objects().size(), 5u);  // "x" had one view
  EXPECT_EQ(set.RemoveObject("robot_red"), 4u);
  EXPECT_EQ(set.RemoveObject("robot_red"), 0u);
  EXPECT_EQ(set.size(), 16u);
  const auto objects = set.Objects();
  EXPECT_EQ(std::count(objects.begin(), objects.end(), "robot_red"), 0);
  // Red queries now go to the only remaining robot mug, never to a removed
  // object.
  ClassifyOptions opt;
  opt.allow_unknown = false;
  for (int i = 0; i < 5; ++i) {
    auto r = set.Classify(gen.View(Specs()[4]), opt);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->label, "robot_white");
    for (const Candidate& c : r->candidates) EXPECT_NE(c.label, "robot_red");
  }
  // Emptying the set brings back kFailedPrecondition.
  for (const auto& s : Specs()) set.RemoveObject(s.name);
  EXPECT_EQ(set.size(), 0u);
  EXPECT_EQ(set.Classify(q, opt).status().code(),
            StatusCode::kFailedPrecondition);
}

// The object-level colour distance each candidate reports must be the
// minimum over *every* view of its object (the grouped colour table with
// bounds must not miss the closest-coloured view), here with 300 views per
// object whose colours vary per view, and again after a change.
float RefColorDistance(const Hist& q, const Hist& m) {
  const std::size_t bins = q.size() / 3;
  double sum = 0.0;
  for (int b = 0; b < 3; ++b) {
    float d = HistogramDistance(Metric::kBhattacharyya, q.data() + b * bins,
                                m.data() + b * bins, bins);
    if (!std::isfinite(d) || d > 6.9f) d = 6.9f;  // kMaxColorDistance
    sum += std::max(0.0f, d);
  }
  return static_cast<float>(sum / 3.0);
}

TEST(ClassifierTest, ObjectColorIsTheMinimumOverEveryViewOfTheObject) {
  Generator gen(4242);
  ModelSet set;
  std::map<std::string, std::vector<Hist>> colors;
  std::uniform_real_distribution<float> shift(-3.0f, 3.0f);
  int64_t id = 1;
  auto add = [&](int per_object) {
    for (const auto& s : Specs()) {
      for (int v = 0; v < per_object; ++v) {
        ViewDescriptor d = gen.View(s);
        // Colours spread well beyond the jitter, so that the groups differ.
        d.color = ColorHist(gen.rng(), s.r + shift(gen.rng()),
                            s.g + shift(gen.rng()), s.b + shift(gen.rng()));
        colors[s.name].push_back(d.color);
        ASSERT_TRUE(set.Add({id++, s.name, d}).ok());
      }
    }
  };
  ClassifyOptions opt;
  opt.allow_unknown = false;
  int checked = 0, mismatches = 0;
  auto check = [&]() {
    for (const auto& s : Specs()) {
      for (int q = 0; q < 4; ++q) {
        ViewDescriptor query = gen.View(s);
        query.color = ColorHist(gen.rng(), s.r + shift(gen.rng()),
                                s.g + shift(gen.rng()), s.b + shift(gen.rng()));
        auto r = set.Classify(query, opt);
        ASSERT_TRUE(r.ok()) << r.status();
        ASSERT_FALSE(r->candidates.empty());
        for (const Candidate& c : r->candidates) {
          float want = std::numeric_limits<float>::infinity();
          for (const Hist& h : colors.at(c.label)) {
            want = std::min(want, RefColorDistance(query.color, h));
          }
          ++checked;
          if (std::fabs(c.color_distance - want) > 2e-5f) ++mismatches;
          EXPECT_NEAR(c.color_distance, want, 2e-5f) << c.label;
        }
      }
    }
  };
  add(300);
  check();
  add(40);  // a change: the table is rebuilt
  check();
  std::printf("[figure] object colour distance vs brute force: %d/%d "
              "candidates equal within 2e-5\n",
              checked - mismatches, checked);
}

TEST(ClassifierTest, ConcurrentClassifyWhileAddingAndRemoving) {
  ModelSet set;
  Generator gen(17);
  Fill(&set, &gen, 6);
  std::vector<ViewDescriptor> extra, queries;
  for (int i = 0; i < 60; ++i) extra.push_back(gen.View(Specs()[i % 5]));
  for (int i = 0; i < 30; ++i) queries.push_back(gen.View(Specs()[i % 5]));
  std::set<std::string> names;
  for (const auto& s : Specs()) names.insert(s.name);
  std::atomic<bool> done{false};
  std::atomic<int> bad{0}, runs{0};
  std::thread writer([&] {
    for (int i = 0; i < 60; ++i) {
      if (!set.Add({1000 + i, Specs()[i % 5].name, extra[i]}).ok()) ++bad;
      if (i % 3 == 2 && !set.RemoveView(1000 + i - 1).ok()) ++bad;
    }
    done = true;
  });
  std::vector<std::thread> readers;
  for (int t = 0; t < 2; ++t) {
    readers.emplace_back([&, t] {
      int i = t;
      while (!done.load() || i < 10) {
        ClassifyOptions opt;
        opt.metric = kAllMetrics[i % kAllMetrics.size()];
        auto r = set.Classify(queries[i % queries.size()], opt);
        ++i;
        if (!r.ok()) {
          ++bad;
          continue;
        }
        ++runs;
        const bool ok_label = r->label == kUnknownLabel || names.count(r->label);
        if (!ok_label || !names.count(r->best_label) || r->candidates.empty() ||
            !(r->confidence >= 0.0f && r->confidence <= 1.0f)) {
          ++bad;
        }
      }
    });
  }
  writer.join();
  for (auto& t : readers) t.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_GT(runs.load(), 0);
  EXPECT_EQ(set.size(), 30u + 60u - 20u);
}

// The calibration's sampled views run in chunks on several threads
// (internal::ParallelChunks); its scales, weights and thresholds, and so
// every score, must be those of a serial pass. 60 views per object: above
// the 2 x 128 views where it starts to split.
TEST(ClassifierTest, ParallelCalibrationEqualsSerial) {
  auto run = [](std::size_t threads) {
    internal::BulkThreadsOverride() = threads;
    ModelSet set;
    Generator gen(23);
    Fill(&set, &gen, 60);
    std::vector<Recognition> out;
    for (int i = 0; i < 14; ++i) {
      auto r = set.Classify(gen.View(Specs()[i % Specs().size()]),
                            ClassifyOptions{});
      EXPECT_TRUE(r.ok()) << r.status();
      if (r.ok()) out.push_back(*r);
    }
    internal::BulkThreadsOverride() = 0;
    return out;
  };
  internal::BulkThreadsOverride() = 3;
  const std::size_t chunks = internal::ChunkCount(Specs().size() * 60, 128);
  internal::BulkThreadsOverride() = 0;
  ASSERT_GE(chunks, 2u) << "the parallel run would be serial too";
  const std::vector<Recognition> serial = run(1);
  const std::vector<Recognition> parallel = run(3);
  ASSERT_EQ(serial.size(), 14u);
  ASSERT_EQ(parallel.size(), serial.size());
  for (std::size_t q = 0; q < serial.size(); ++q) {
    EXPECT_EQ(parallel[q].label, serial[q].label) << q;
    EXPECT_EQ(parallel[q].confidence, serial[q].confidence) << q;
    ASSERT_EQ(parallel[q].candidates.size(), serial[q].candidates.size());
    for (std::size_t c = 0; c < serial[q].candidates.size(); ++c) {
      EXPECT_EQ(parallel[q].candidates[c].view_id,
                serial[q].candidates[c].view_id);
      EXPECT_EQ(parallel[q].candidates[c].score, serial[q].candidates[c].score);
    }
  }
}

void ExpectSameRecognition(const Recognition& got, const Recognition& want) {
  EXPECT_EQ(got.label, want.label);
  EXPECT_EQ(got.best_label, want.best_label);
  EXPECT_EQ(got.confidence, want.confidence);
  EXPECT_EQ(got.unknown_reason, want.unknown_reason);
  ASSERT_EQ(got.candidates.size(), want.candidates.size());
  for (std::size_t c = 0; c < want.candidates.size(); ++c) {
    EXPECT_EQ(got.candidates[c].view_id, want.candidates[c].view_id) << c;
    EXPECT_EQ(got.candidates[c].score, want.candidates[c].score) << c;
  }
}

// A restart takes back what Prepare computed (SavePrepared, then
// LoadPrepared into a set of the same views): the same index lists and
// calibrations, so every Classify answers as the saved set does, with no
// Prepare pass. 4200 views: above the index's exact_search_max (4096), so
// the lists are part of the snapshot.
TEST(ClassifierTest, PreparedSnapshotRestoresTheSameResults) {
  auto fill = [](ModelSet* set) {
    Generator gen(31);
    Fill(set, &gen, 840);
  };
  ModelSet original;
  fill(&original);
  const ClassifyOptions opt;  // the defaults, which mugshotd prepares
  ClassifyOptions kl;
  kl.metric = Metric::kKL;
  kl.stages = Stages::kVfhGeometry;
  EXPECT_FALSE(original.IsPrepared(opt));
  ASSERT_TRUE(original.Prepare(opt).ok());
  ASSERT_TRUE(original.Prepare(kl).ok());
  EXPECT_TRUE(original.IsPrepared(opt));
  const std::string bytes = original.SavePrepared();

  ModelSet restored;
  fill(&restored);
  EXPECT_FALSE(restored.IsPrepared(opt));
  ASSERT_TRUE(restored.LoadPrepared(bytes).ok());
  EXPECT_TRUE(restored.IsPrepared(opt));
  EXPECT_TRUE(restored.IsPrepared(kl));
  EXPECT_EQ(restored.SavePrepared(), bytes);
  Generator queries(77);
  for (int i = 0; i < 20; ++i) {
    const ViewDescriptor q = queries.View(Specs()[i % Specs().size()]);
    for (const ClassifyOptions& o : {opt, kl}) {
      SCOPED_TRACE(::testing::Message()
                   << "query " << i << " metric " << MetricName(o.metric));
      auto want = original.Classify(q, o);
      auto got = restored.Classify(q, o);
      ASSERT_TRUE(want.ok() && got.ok());
      ExpectSameRecognition(*got, *want);
    }
  }
  // Damaged bytes (fixed seed, one to four flipped bytes anywhere, lists
  // included): refused with kDataLoss/kInvalidArgument/kFailedPrecondition,
  // or taken (a flipped centroid still makes valid lists); never a crash,
  // and the set answers afterwards either way.
  std::mt19937 flips(2026);
  for (int round = 0; round < 48; ++round) {
    std::string b = bytes;
    const int n = 1 + static_cast<int>(flips() % 4);
    for (int i = 0; i < n; ++i)
      b[flips() % b.size()] ^= char(1 + flips() % 255);
    const Status s = restored.LoadPrepared(b);
    EXPECT_TRUE(s.ok() || s.code() == StatusCode::kDataLoss ||
                s.code() == StatusCode::kInvalidArgument ||
                s.code() == StatusCode::kFailedPrecondition)
        << s;
    auto r = restored.Classify(queries.View(Specs()[0]), opt);
    EXPECT_TRUE(r.ok()) << r.status();
  }
  // A change makes the taken-back calibration stale, as a computed one.
  Generator more(5);
  ASSERT_TRUE(restored.Add({999999, "mug_small", more.View(Specs()[0])}).ok());
  EXPECT_FALSE(restored.IsPrepared(opt));
}

// Bytes that are not a snapshot of these views: the specific error, and the
// set stays unprepared (Prepare then recomputes). Below exact_search_max, so
// the snapshot holds calibrations only (the other layout).
TEST(ClassifierTest, PreparedSnapshotThatDoesNotFitIsRefusedAndChangesNothing) {
  auto fill = [](ModelSet* set, int per_object) {
    Generator gen(32);
    Fill(set, &gen, per_object);
  };
  ModelSet original;
  fill(&original, 30);
  const ClassifyOptions opt;
  ASSERT_TRUE(original.Prepare(opt).ok());
  const std::string bytes = original.SavePrepared();

  ModelSet target;
  fill(&target, 30);
  auto expect_refused = [&](const std::string& b, StatusCode code,
                            const std::string& what) {
    SCOPED_TRACE(what);
    Status s = target.LoadPrepared(b);
    EXPECT_EQ(s.code(), code) << s;
    EXPECT_FALSE(s.message().empty());
    EXPECT_FALSE(target.IsPrepared(opt));
  };
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    expect_refused(bytes.substr(0, n), StatusCode::kDataLoss,
                   "truncated to " + std::to_string(n));
  }
  expect_refused(bytes + '\0', StatusCode::kDataLoss, "a trailing byte");
  {
    std::string b = bytes;
    b[0] ^= 0x20;
    expect_refused(b, StatusCode::kDataLoss, "bad magic");
  }
  {
    std::string b = bytes;
    b[12] ^= 0x01;  // the first byte of the code hash (after magic, format,
                    // its length)
    expect_refused(b, StatusCode::kFailedPrecondition, "other code");
  }
  {
    std::string b = bytes;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::memcpy(&b[b.size() - sizeof(double)], &nan, sizeof(double));
    expect_refused(b, StatusCode::kDataLoss, "a NaN threshold");
  }
  {
    std::string b = bytes;
    const double negative = -1.0;  // the first figure: the VFH scale
    std::memcpy(&b[b.size() - 9 * sizeof(double)], &negative, sizeof(double));
    expect_refused(b, StatusCode::kDataLoss, "a negative scale");
  }
  {
    ModelSet fewer;
    fill(&fewer, 29);
    Status s = fewer.LoadPrepared(bytes);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s;
    EXPECT_FALSE(fewer.IsPrepared(opt));
  }
  // The intact bytes still fit.
  ASSERT_TRUE(target.LoadPrepared(bytes).ok());
  EXPECT_TRUE(target.IsPrepared(opt));
}

}  // namespace
}  // namespace mugshot
