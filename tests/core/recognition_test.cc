// Recognition accuracy on PCL's VFH kitchen data (12 objects and the box
// beside them, 70 pre-segmented clusters) with leave-one-view-out
// cross-validation.
#include <gtest/gtest.h>
#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/core/classifier.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/metrics.h"
#include "mugshot/core/pipeline.h"
#include "mugshot/core/segmentation.h"
#include "scene_results.h"
#include "test_data.h"

namespace mugshot {
namespace {

namespace fs = std::filesystem;

struct KitchenView {
  std::string label;
  std::string file;
  Cloud::Ptr cloud;
  pcl::PointCloud<pcl::Normal>::Ptr normals;
  std::vector<float> pcl_vfh;  // PCL's own descriptor, as stored
};

std::vector<KitchenView> LoadKitchen() {
  std::vector<KitchenView> out;
  const fs::path root = testing::DataPath("vfh-kitchen");
  std::vector<fs::path> files;
  for (const auto& dir : fs::directory_iterator(root)) {
    if (!dir.is_directory()) continue;
    for (const auto& f : fs::directory_iterator(dir.path())) {
      const std::string name = f.path().filename().string();
      if (name.size() > 9 && name.substr(name.size() - 9) == "_nxyz.pcd") {
        files.push_back(f.path());
      }
    }
  }
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files) {
    KitchenView v;
    v.label = f.parent_path().filename().string();
    v.file = f.filename().string();
    pcl::PCLPointCloud2 blob;
    if (pcl::io::loadPCDFile(f.string(), blob) != 0) {
      ADD_FAILURE() << "cannot read " << f;
      continue;
    }
    v.cloud.reset(new Cloud);
    v.normals.reset(new pcl::PointCloud<pcl::Normal>);
    pcl::fromPCLPointCloud2(blob, *v.cloud);
    pcl::fromPCLPointCloud2(blob, *v.normals);
    fs::path vfh_file = f;
    vfh_file.replace_filename(f.stem().string() + "_vfh.pcd");
    pcl::PointCloud<pcl::VFHSignature308> sig;
    if (pcl::io::loadPCDFile(vfh_file.string(), sig) != 0 || sig.empty()) {
      ADD_FAILURE() << "cannot read " << vfh_file;
      continue;
    }
    v.pcl_vfh.assign(sig[0].histogram, sig[0].histogram + kVfhBins);
    out.push_back(std::move(v));
  }
  return out;
}

const std::vector<KitchenView>& Kitchen() {
  static const std::vector<KitchenView>* views =
      new std::vector<KitchenView>(LoadKitchen());
  return *views;
}

// The PCL tutorial's recogniser: 1-NN by chi-square on PCL's raw histograms.
double BaselineAccuracy(const std::vector<KitchenView>& views) {
  int ok = 0;
  for (std::size_t i = 0; i < views.size(); ++i) {
    float best = std::numeric_limits<float>::infinity();
    std::size_t arg = i;
    for (std::size_t j = 0; j < views.size(); ++j) {
      if (j == i) continue;
      const float d = HistogramDistance(Metric::kChi2, views[i].pcl_vfh.data(),
                                        views[j].pcl_vfh.data(), kVfhBins);
      if (d < best) {
        best = d;
        arg = j;
      }
    }
    ok += views[arg].label == views[i].label;
  }
  return double(ok) / views.size();
}

StatusOr<std::vector<ViewDescriptor>> Describe(
    const std::vector<KitchenView>& views, const DescriptorOptions& d) {
  PipelineOptions opt;
  opt.descriptors = d;
  std::vector<ViewDescriptor> out;
  for (const KitchenView& v : views) {
    auto desc = DescribeView(*v.cloud, InputKind::kCluster, std::nullopt, opt);
    if (!desc.ok()) return desc.status();
    out.push_back(std::move(desc).value());
  }
  return out;
}

// Leave-one-view-out: each view is classified by a model set holding all
// the other views.
double LooAccuracy(const std::vector<KitchenView>& views,
                   const std::vector<ViewDescriptor>& desc, Metric metric,
                   Stages stages, std::vector<std::string>* errors = nullptr) {
  ModelSet set;
  for (std::size_t i = 0; i < views.size(); ++i) {
    EXPECT_TRUE(set.Add({static_cast<int64_t>(i), views[i].label, desc[i]}).ok());
  }
  ClassifyOptions opt;
  opt.metric = metric;
  opt.stages = stages;
  opt.allow_unknown = false;
  int ok = 0;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const int64_t id = static_cast<int64_t>(i);
    EXPECT_TRUE(set.RemoveView(id).ok());
    auto r = set.Classify(desc[i], opt);
    EXPECT_TRUE(r.ok()) << r.status();
    if (r.ok() && r->label == views[i].label) {
      ++ok;
    } else if (r.ok() && errors) {
      std::string detail;
      const Geometry& g = desc[i].geometry;
      char buf[200];
      std::snprintf(buf, sizeof(buf), " (h=%.0f M=%.0f m=%.0f mm)",
                    1000 * g.height_m, 1000 * g.major_m, 1000 * g.minor_m);
      detail = buf;
      for (std::size_t c = 0; c < std::min<std::size_t>(4, r->candidates.size()); ++c) {
        const Candidate& k = r->candidates[c];
        std::snprintf(buf, sizeof(buf),
                      "\n      %s vfh=%.3g dh=%.0f dM=%.0f dm=%.0f geo=%.2f col=%.2f score=%.2f",
                      k.label.c_str(), k.vfh_distance, k.height_diff_mm,
                      k.major_diff_mm, k.minor_diff_mm, k.geometry_distance,
                      k.color_distance, k.score);
        detail += buf;
      }
      errors->push_back(views[i].label + "/" + views[i].file + " -> " +
                        r->label + detail);
    }
    EXPECT_TRUE(set.Add({id, views[i].label, desc[i]}).ok());
  }
  return double(ok) / views.size();
}

constexpr Stages kAllStages[] = {Stages::kVfh, Stages::kVfhGeometry,
                                 Stages::kVfhGeometryColor};

TEST(KitchenRecognitionTest, LeaveOneViewOutBeatsThePclBaseline) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const auto& views = Kitchen();
  ASSERT_EQ(views.size(), 70u);
  std::map<std::string, int> per_label;
  for (const auto& v : views) ++per_label[v.label];
  // 12 kitchen objects and `box/`: the two clusters that show the box beside
  // the turntable (../shared/data/README.md).
  ASSERT_EQ(per_label.size(), 13u);
  ASSERT_EQ(per_label.at("box"), 2);

  const double baseline = BaselineAccuracy(views);
  std::printf("[figure] kitchen LOO baseline (PCL *_vfh.pcd, chi2, 1-NN): "
              "%.3f\n", baseline);

  const DescriptorOptions dopt;  // the defaults every user gets
  auto desc = Describe(views, dopt);
  ASSERT_TRUE(desc.ok()) << desc.status();

  double best = 0.0;
  std::string best_name;
  for (Metric m : kAllMetrics) {
    for (Stages s : kAllStages) {
      const double acc = LooAccuracy(views, *desc, m, s);
      std::printf("[figure] kitchen LOO metric=%s stages=%s: %.3f\n",
                  std::string(MetricName(m)).c_str(), StagesName(s), acc);
      if (acc > best) {
        best = acc;
        best_name = std::string(MetricName(m)) + " " + StagesName(s);
      }
    }
  }
  std::vector<std::string> errors;
  const ClassifyOptions defaults;
  const double def = LooAccuracy(views, *desc, defaults.metric,
                                 defaults.stages, &errors);
  std::printf("[figure] kitchen LOO default (metric=%s stages=%s): %.3f; "
              "best %s: %.3f\n",
              std::string(MetricName(defaults.metric)).c_str(),
              StagesName(defaults.stages), def, best_name.c_str(), best);
  for (const auto& e : errors) std::printf("  miss: %s\n", e.c_str());
  EXPECT_GE(best, baseline);
  // The default setting may trail the tutorial baseline by at most one of
  // the 70 views: the defaults are chosen for tabletop scenes with a known
  // plane and real colour, neither of which this data set has.
  EXPECT_GE(def, baseline - 1.0 / views.size() - 1e-9);
}

}  // namespace
}  // namespace mugshot

namespace mugshot {
namespace {

TEST(KitchenRecognitionTest, RecognizeClusterAgreesWithClassify) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const auto& views = Kitchen();
  ASSERT_GE(views.size(), 2u);
  PipelineOptions opt;
  auto desc = Describe(views, opt.descriptors);
  ASSERT_TRUE(desc.ok());
  ModelSet set;
  for (std::size_t i = 1; i < views.size(); ++i) {
    ASSERT_TRUE(set.Add({static_cast<int64_t>(i), views[i].label, (*desc)[i]}).ok());
  }
  EXPECT_EQ(DetectInputKind(*views[0].cloud), InputKind::kCluster);
  auto r = RecognizeCluster(*views[0].cloud, std::nullopt, set, opt);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->objects.size(), 1u);
  const ObjectResult& o = r->objects[0];
  auto direct = set.Classify((*desc)[0], opt.classify);
  ASSERT_TRUE(direct.ok());
  EXPECT_EQ(o.recognition.label, direct->label);
  // The object is the cluster without its flying pixels (a few of the
  // tutorial's points, at its silhouette).
  std::vector<int> kept;
  DropBackground(*views[0].cloud, opt.segmentation, &kept);
  EXPECT_EQ(o.indices, kept);
  EXPECT_GE(o.indices.size(), views[0].cloud->size() * 99 / 100);
  EXPECT_FALSE(r->plane.has_value());
  // The boxes enclose the points and agree with the descriptor geometry
  // (min-area rectangle extents do not depend on the in-plane frame).
  for (int i : kept) {
    const auto& p = (*views[0].cloud)[i];
    EXPECT_TRUE((p.getVector3fMap().array() >= o.camera_box.min.array() - 1e-6f).all());
    EXPECT_TRUE((p.getVector3fMap().array() <= o.camera_box.max.array() + 1e-6f).all());
  }
  EXPECT_NEAR(o.plane_box.extents.x(), o.descriptor.geometry.major_m, 2e-3);
  EXPECT_NEAR(o.plane_box.extents.y(), o.descriptor.geometry.minor_m, 2e-3);
  EXPECT_NEAR(o.plane_box.extents.z(), o.descriptor.geometry.height_m, 2e-3);
  EXPECT_GE(r->timings.total_ms, r->timings.descriptors_ms);
  EXPECT_GT(r->timings.descriptors_ms, 0.0);
  // Errors pass through: an empty model set.
  ModelSet empty;
  EXPECT_EQ(RecognizeCluster(*views[0].cloud, std::nullopt, empty, opt)
                .status()
                .code(),
            StatusCode::kFailedPrecondition);
}

// The Kinect milk-carton scene and the carton's own view (PCL's test data).
void LoadMilkScene(Cloud* scene, Cloud* milk) {
  ASSERT_EQ(
      pcl::io::loadPCDFile(
          testing::DataPath("pcl-scenes/milk_cartoon_all_small_clorox.pcd")
              .string(),
          *scene),
      0);
  ASSERT_EQ(pcl::io::loadPCDFile(
                testing::DataPath("pcl-scenes/milk_color.pcd").string(), *milk),
            0);
}

TEST(SceneRecognitionTest, RecognizesTheMilkCartonScene) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
  Cloud scene, milk;
  ASSERT_NO_FATAL_FAILURE(LoadMilkScene(&scene, &milk));
  EXPECT_EQ(DetectInputKind(scene), InputKind::kScene);
  EXPECT_EQ(DetectInputKind(milk), InputKind::kCluster);
  PipelineOptions opt;
  auto view = DescribeView(milk, InputKind::kCluster, std::nullopt, opt);
  ASSERT_TRUE(view.ok()) << view.status();
  ModelSet set;
  ASSERT_TRUE(set.Add({1, "milk", *view}).ok());
  opt.max_objects = 2;
  auto r = RecognizeScene(scene, set, opt);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_TRUE(r->plane.has_value());
  EXPECT_GE(r->objects.size(), 1u);
  EXPECT_LE(r->objects.size(), 2u);
  for (std::size_t i = 0; i < r->objects.size(); ++i) {
    const ObjectResult& o = r->objects[i];
    EXPECT_FALSE(o.indices.empty());
    if (i > 0) {
      EXPECT_GE(r->objects[i - 1].indices.size(), o.indices.size());
    }
    EXPECT_TRUE(o.descriptor.geometry.plane_known);
    EXPECT_NEAR(o.plane_box.extents.z(), o.descriptor.geometry.height_m, 2e-3);
    EXPECT_GE(o.plane_box.yaw_rad, -1.5708f);
    EXPECT_LE(o.plane_box.yaw_rad, 1.5708f);
    // The base centre lies on the plane.
    const Eigen::Vector4f& c = r->plane->coefficients;
    EXPECT_NEAR(c.head<3>().dot(o.plane_box.base_center) + c[3], 0.0f, 1e-3f);
  }
  EXPECT_GT(r->timings.segmentation_ms, 0.0);
  EXPECT_GE(r->timings.total_ms, r->timings.segmentation_ms);
  std::printf("[figure] milk scene: %zu objects (max 2), first=%s conf=%.2f, "
              "seg %.0f ms, desc %.0f ms, match %.1f ms\n",
              r->objects.size(),
              r->objects.empty() ? "-" : r->objects[0].recognition.label.c_str(),
              r->objects.empty() ? 0.0 : r->objects[0].recognition.confidence,
              r->timings.segmentation_ms, r->timings.descriptors_ms,
              r->timings.matching_ms);
}

// PipelineOptions::threads spreads the clusters over helper threads; the
// result must be the one a single thread gives, in the same order, and the
// cancellation hook (which may hold a server call's context) must only be
// polled on the calling thread.
TEST(SceneRecognitionTest, ThreadsDoNotChangeTheResult) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
  Cloud scene, milk;
  ASSERT_NO_FATAL_FAILURE(LoadMilkScene(&scene, &milk));
  PipelineOptions opt;
  opt.max_objects = 0;
  auto view = DescribeView(milk, InputKind::kCluster, std::nullopt, opt);
  ASSERT_TRUE(view.ok()) << view.status();
  ModelSet set;
  ASSERT_TRUE(set.Add({1, "milk", *view}).ok());

  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<int> polls{0}, foreign_polls{0};
  opt.cancelled = [&] {
    ++polls;
    if (std::this_thread::get_id() != caller) ++foreign_polls;
    return false;
  };
  opt.threads = 1;
  auto serial = RecognizeScene(scene, set, opt);
  ASSERT_TRUE(serial.ok()) << serial.status();
  ASSERT_GE(serial->objects.size(), 4u);  // enough to spread
  // Once before each cluster, and between the segmentation's passes.
  const int serial_polls = polls.exchange(0);
  EXPECT_GT(serial_polls, static_cast<int>(serial->objects.size()));
  for (int threads : {2, 3, 8}) {
    opt.threads = threads;
    auto par = RecognizeScene(scene, set, opt);
    ASSERT_TRUE(par.ok()) << par.status();
    ::mugshot::testing::ExpectSameSceneResult(*serial, *par, threads);
    EXPECT_GE(par->timings.total_ms,
              par->timings.descriptors_ms + par->timings.matching_ms);
  }
  EXPECT_GT(polls.load(), 0);
  EXPECT_EQ(foreign_polls.load(), 0);

  // Cancelled from the second poll on: inside the segmentation, which
  // stops there.
  int calls = 0;
  opt.cancelled = [&] { return ++calls > 1; };
  opt.threads = 1;
  auto r = RecognizeScene(scene, set, opt);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDeadlineExceeded);
  // With helpers the caller polls only before the clusters it claims, and
  // the helpers may claim all the rest first: then the work is done and is
  // returned whole. Either way never a partial result.
  for (int round = 0; round < 5; ++round) {
    calls = 0;
    opt.threads = 3;
    auto p = RecognizeScene(scene, set, opt);
    if (!p.ok()) {
      EXPECT_EQ(p.status().code(), StatusCode::kDeadlineExceeded);
      continue;
    }
    ASSERT_EQ(p->objects.size(), serial->objects.size());
    for (std::size_t i = 0; i < p->objects.size(); ++i) {
      EXPECT_EQ(p->objects[i].indices, serial->objects[i].indices) << i;
    }
  }
}

// Descriptor-option sweep for tuning; opt-in (MUGSHOT_KITCHEN_SWEEP=1)
// because it recomputes every descriptor once per setting.
TEST(KitchenRecognitionTest, DescriptorOptionSweep) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  if (std::getenv("MUGSHOT_KITCHEN_SWEEP") == nullptr) {
    GTEST_SKIP() << "set MUGSHOT_KITCHEN_SWEEP=1 to run the sweep";
  }
  const auto& views = Kitchen();
  struct Setting {
    const char* name;
    DescriptorOptions o;
  };
  std::vector<Setting> settings;
  auto add = [&](const char* name, auto f) {
    DescriptorOptions o;
    f(o);
    settings.push_back({name, o});
  };
  add("default", [](DescriptorOptions&) {});
  add("voxel=0.003", [](DescriptorOptions& o) { o.voxel_leaf_m = 0.003f; });
  add("voxel=0", [](DescriptorOptions& o) { o.voxel_leaf_m = 0.0f; });
  add("normal_r=0.01", [](DescriptorOptions& o) { o.normal_radius_m = 0.01f; });
  add("normal_r=0.02", [](DescriptorOptions& o) { o.normal_radius_m = 0.02f; });
  add("normal_r=0.03", [](DescriptorOptions& o) { o.normal_radius_m = 0.03f; });
  add("voxel=0.003,normal_r=0.01", [](DescriptorOptions& o) {
    o.voxel_leaf_m = 0.003f;
    o.normal_radius_m = 0.01f;
  });
  add("size_component", [](DescriptorOptions& o) { o.vfh_size_component = true; });
  add("normalize_distances",
      [](DescriptorOptions& o) { o.vfh_normalize_distances = true; });
  add("rgb", [](DescriptorOptions& o) { o.color_space = ColorSpace::kRgb; });
  for (const Setting& s : settings) {
    auto desc = Describe(views, s.o);
    ASSERT_TRUE(desc.ok()) << s.name << ": " << desc.status();
    for (Metric m : {Metric::kL1, Metric::kChi2, Metric::kHIK}) {
      std::printf("[sweep] %-28s metric=%-5s", s.name,
                  std::string(MetricName(m)).c_str());
      for (Stages st : kAllStages) {
        std::printf(" %s=%.3f", StagesName(st), LooAccuracy(views, *desc, m, st));
      }
      std::printf("\n");
      std::fflush(stdout);
    }
  }
}

}  // namespace
}  // namespace mugshot
