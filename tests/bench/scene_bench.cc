// Segmentation, per-cluster descriptors and the whole recognition pipeline
// on real VGA scenes, each next to the PCL-tutorial baseline in the same
// process:
//   seg/      SegmentScene vs the cluster-extraction tutorial
//             (VoxelGrid 1 cm, iterative RANSAC plane removal 2 cm,
//             EuclideanClusterExtraction 2 cm).
//   desc/     ComputeDescriptors (and its geometry / colour stages) vs the
//             VFH tutorial (NormalEstimation r = 3 cm + VFHEstimation on the
//             full-resolution cluster).
//   pipeline/ RecognizeScene vs tutorial segmentation + tutorial VFH per
//             cluster + FLANN linear chi2 over the same model views.
#include <benchmark/benchmark.h>
#include <flann/flann.hpp>
#include <pcl/features/normal_3d.h>
#include <pcl/features/vfh.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <cstdio>
#include <memory>

#include "bench_common.h"
#include "mugshot/core/classifier.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/pipeline.h"
#include "mugshot/core/segmentation.h"

namespace mugshot::bench {
namespace {

using PointT = pcl::PointXYZRGB;
using CloudT = pcl::PointCloud<PointT>;

// ---------------------------------------------------------------- baseline

// PCL's cluster_extraction tutorial, verbatim parameters. Returns the
// clusters (as clouds of the downsampled points).
std::vector<CloudT::Ptr> TutorialSegment(const CloudT::ConstPtr& scene) {
  CloudT::Ptr filtered(new CloudT);
  pcl::VoxelGrid<PointT> vg;
  vg.setInputCloud(scene);
  vg.setLeafSize(0.01f, 0.01f, 0.01f);
  vg.filter(*filtered);

  pcl::SACSegmentation<PointT> seg;
  pcl::PointIndices::Ptr inliers(new pcl::PointIndices);
  pcl::ModelCoefficients::Ptr coefficients(new pcl::ModelCoefficients);
  seg.setOptimizeCoefficients(true);
  seg.setModelType(pcl::SACMODEL_PLANE);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setMaxIterations(100);
  seg.setDistanceThreshold(0.02);
  const std::size_t nr_points = filtered->size();
  CloudT::Ptr rest(new CloudT);
  while (filtered->size() > 0.3 * nr_points) {
    seg.setInputCloud(filtered);
    seg.segment(*inliers, *coefficients);
    if (inliers->indices.empty()) break;
    pcl::ExtractIndices<PointT> extract;
    extract.setInputCloud(filtered);
    extract.setIndices(inliers);
    extract.setNegative(true);
    extract.filter(*rest);
    filtered.swap(rest);
  }

  pcl::search::KdTree<PointT>::Ptr tree(new pcl::search::KdTree<PointT>);
  tree->setInputCloud(filtered);
  std::vector<pcl::PointIndices> cluster_indices;
  pcl::EuclideanClusterExtraction<PointT> ec;
  ec.setClusterTolerance(0.02);
  ec.setMinClusterSize(100);
  ec.setMaxClusterSize(25000);
  ec.setSearchMethod(tree);
  ec.setInputCloud(filtered);
  ec.extract(cluster_indices);
  std::vector<CloudT::Ptr> out;
  for (const auto& ci : cluster_indices) {
    CloudT::Ptr c(new CloudT);
    for (int i : ci.indices) c->push_back((*filtered)[i]);
    out.push_back(c);
  }
  return out;
}

// PCL's VFH tutorial: radius normals (3 cm), then VFHEstimation.
std::vector<float> TutorialVfh(const CloudT::ConstPtr& cluster) {
  pcl::search::KdTree<PointT>::Ptr tree(new pcl::search::KdTree<PointT>);
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  pcl::NormalEstimation<PointT, pcl::Normal> ne;
  ne.setInputCloud(cluster);
  ne.setSearchMethod(tree);
  ne.setRadiusSearch(0.03);
  ne.compute(*normals);
  pcl::VFHEstimation<PointT, pcl::Normal, pcl::VFHSignature308> vfh;
  vfh.setInputCloud(cluster);
  vfh.setInputNormals(normals);
  vfh.setSearchMethod(tree);
  pcl::PointCloud<pcl::VFHSignature308> sig;
  vfh.compute(sig);
  std::vector<float> h(308);
  double sum = 0;
  for (int i = 0; i < 308; ++i) sum += h[i] = sig[0].histogram[i];
  for (float& v : h) v = static_cast<float>(v / std::max(sum, 1e-12));
  return h;
}

// ---------------------------------------------------------------- data

CloudT::Ptr FiniteOnly(const CloudT& c) {
  CloudT::Ptr out(new CloudT);
  for (const auto& p : c) {
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) {
      out->push_back(p);
    }
  }
  return out;
}

struct Data {
  std::map<std::string, CloudT::Ptr> scenes;  // organized VGA
  std::vector<KitchenCluster> clusters;
  // Models: kitchen clusters + the milk carton.
  std::unique_ptr<ModelSet> models;
  std::vector<float> tutorial_models;  // rows of 308, same views
  std::vector<std::string> tutorial_labels;
  std::size_t model_count = 0;
};

const Data& GetData(bool tiny) {
  static Data* d = [tiny] {
    auto* out = new Data;
    const std::string dir = DataDir();
    for (const auto& [name, path] :
         {std::pair<std::string, std::string>{
              "milk_cartoon", dir + "/pcl-scenes/milk_cartoon_all_small_clorox.pcd"},
          {"mosd_learn10", dir + "/mosd/learn10.pcd"}}) {
      CloudT::Ptr c(new CloudT);
      if (pcl::io::loadPCDFile(path, *c) == 0 && !c->empty()) {
        out->scenes[name] = c;
      }
      if (tiny) break;
    }
    out->clusters = LoadKitchenClusters(tiny ? 3 : 1000);
    out->models = std::make_unique<ModelSet>();
    const DescriptorOptions opts;
    int64_t id = 1;
    auto add_model = [&](const std::string& label, const CloudT::Ptr& cloud) {
      auto desc = ComputeDescriptors(*cloud, std::nullopt, opts);
      if (!desc.ok()) return;
      if (!out->models->Add({id++, label, std::move(desc).value()}).ok()) return;
      const std::vector<float> h = TutorialVfh(FiniteOnly(*cloud));
      out->tutorial_models.insert(out->tutorial_models.end(), h.begin(), h.end());
      out->tutorial_labels.push_back(label);
    };
    for (const KitchenCluster& c : out->clusters) add_model(c.label, c.cloud);
    CloudT::Ptr milk(new CloudT);
    if (pcl::io::loadPCDFile(dir + "/pcl-scenes/milk_color.pcd", *milk) == 0) {
      add_model("milk", milk);
    }
    out->model_count = out->tutorial_labels.size();
    return out;
  }();
  return *d;
}

// ---------------------------------------------------------------- seg/

void BM_SegmentScene(benchmark::State& state, std::string scene, bool tiny) {
  const Data& d = GetData(tiny);
  auto it = d.scenes.find(scene);
  if (it == d.scenes.end()) return state.SkipWithError("scene missing");
  const SegmentationOptions opts;
  std::size_t objects = 0;
  for (auto _ : state) {
    auto r = SegmentScene(*it->second, opts);
    if (!r.ok()) return state.SkipWithError(r.status().ToString().c_str());
    objects = r->objects.size();
  }
  state.counters["objects"] = static_cast<double>(objects);
}

void BM_TutorialSegment(benchmark::State& state, std::string scene, bool tiny) {
  const Data& d = GetData(tiny);
  auto it = d.scenes.find(scene);
  if (it == d.scenes.end()) return state.SkipWithError("scene missing");
  std::size_t objects = 0;
  for (auto _ : state) objects = TutorialSegment(it->second).size();
  state.counters["objects"] = static_cast<double>(objects);
}

// ---------------------------------------------------------------- desc/

template <typename Fn>
void PerCluster(benchmark::State& state, bool tiny, Fn fn) {
  const Data& d = GetData(tiny);
  if (d.clusters.empty()) return state.SkipWithError("no kitchen clusters");
  double points = 0;
  for (const auto& c : d.clusters) points += c.cloud->size();
  std::size_t i = 0;
  for (auto _ : state) {
    fn(d.clusters[i % d.clusters.size()]);
    ++i;
  }
  state.counters["mean_points"] = points / d.clusters.size();
  state.counters["clusters"] = static_cast<double>(d.clusters.size());
}

void BM_ComputeDescriptors(benchmark::State& state, bool tiny) {
  const DescriptorOptions opts;
  PerCluster(state, tiny, [&](const KitchenCluster& c) {
    auto r = ComputeDescriptors(*c.cloud, std::nullopt, opts);
    benchmark::DoNotOptimize(r);
  });
}

void BM_Geometry(benchmark::State& state, bool tiny) {
  PerCluster(state, tiny, [&](const KitchenCluster& c) {
    benchmark::DoNotOptimize(ComputeGeometry(*c.cloud, std::nullopt));
  });
}

void BM_Color(benchmark::State& state, bool tiny) {
  PerCluster(state, tiny, [&](const KitchenCluster& c) {
    benchmark::DoNotOptimize(
        ComputeColorHistogram(*c.cloud, 16, ColorSpace::kRgb));
  });
}

void BM_TutorialVfh(benchmark::State& state, bool tiny) {
  PerCluster(state, tiny, [&](const KitchenCluster& c) {
    benchmark::DoNotOptimize(TutorialVfh(c.cloud));
  });
}

// ---------------------------------------------------------------- pipeline/

void BM_RecognizeScene(benchmark::State& state, std::string scene, bool tiny) {
  const Data& d = GetData(tiny);
  auto it = d.scenes.find(scene);
  if (it == d.scenes.end()) return state.SkipWithError("scene missing");
  if (d.models->size() == 0) return state.SkipWithError("no models");
  const PipelineOptions opts;
  // Warm-up: ModelSet derives its thresholds lazily on the first Classify.
  (void)RecognizeScene(*it->second, *d.models, opts);
  Timings t;
  std::size_t objects = 0;
  for (auto _ : state) {
    auto r = RecognizeScene(*it->second, *d.models, opts);
    if (!r.ok()) return state.SkipWithError(r.status().ToString().c_str());
    objects = r->objects.size();
    t.segmentation_ms += r->timings.segmentation_ms;
    t.descriptors_ms += r->timings.descriptors_ms;
    t.matching_ms += r->timings.matching_ms;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["objects"] = static_cast<double>(objects);
  state.counters["models"] = static_cast<double>(d.model_count);
  state.counters["seg_ms"] = t.segmentation_ms / n;
  state.counters["desc_ms"] = t.descriptors_ms / n;
  state.counters["match_ms"] = t.matching_ms / n;
}

void BM_TutorialPipeline(benchmark::State& state, std::string scene,
                         bool tiny) {
  const Data& d = GetData(tiny);
  auto it = d.scenes.find(scene);
  if (it == d.scenes.end()) return state.SkipWithError("scene missing");
  if (d.model_count == 0) return state.SkipWithError("no models");
  flann::Matrix<float> data(const_cast<float*>(d.tutorial_models.data()),
                            d.model_count, 308);
  flann::Index<flann::ChiSquareDistance<float>> index(
      data, flann::LinearIndexParams());
  index.buildIndex();
  const std::size_t k = std::min<std::size_t>(10, d.model_count);
  std::vector<int> idx(k);
  std::vector<float> dist(k);
  flann::Matrix<int> indices(idx.data(), 1, k);
  flann::Matrix<float> dists(dist.data(), 1, k);
  std::size_t objects = 0;
  for (auto _ : state) {
    const auto clusters = TutorialSegment(it->second);
    objects = clusters.size();
    for (const auto& c : clusters) {
      std::vector<float> h = TutorialVfh(c);
      flann::Matrix<float> q(h.data(), 1, 308);
      index.knnSearch(q, indices, dists, k, flann::SearchParams());
      benchmark::DoNotOptimize(idx.data());
    }
  }
  state.counters["objects"] = static_cast<double>(objects);
  state.counters["models"] = static_cast<double>(d.model_count);
}

}  // namespace
}  // namespace mugshot::bench

int main(int argc, char** argv) {
  using namespace mugshot;  // NOLINT: a .cc main
  const bool tiny = bench::ConsumeTinyFlag(&argc, argv);
  auto reg = [](const std::string& name, auto fn, auto... args) {
    return benchmark::RegisterBenchmark(name.c_str(), fn, args...)
        ->Unit(benchmark::kMillisecond)
        // All threads' CPU: robust on a shared machine, and honest if core
        // code ever goes parallel.
        ->MeasureProcessCPUTime();
  };
  std::vector<std::string> scenes = {"milk_cartoon"};
  if (!tiny) scenes.push_back("mosd_learn10");
  for (const std::string& s : scenes) {
    reg("seg/mugshot/" + s, bench::BM_SegmentScene, s, tiny);
    reg("seg/tutorial/" + s, bench::BM_TutorialSegment, s, tiny);
  }
  reg("desc/mugshot/all_stages", bench::BM_ComputeDescriptors, tiny);
  reg("desc/mugshot/geometry", bench::BM_Geometry, tiny)
      ->Unit(benchmark::kMicrosecond);
  reg("desc/mugshot/color", bench::BM_Color, tiny)
      ->Unit(benchmark::kMicrosecond);
  reg("desc/tutorial/normals_r3cm+vfh", bench::BM_TutorialVfh, tiny);
  for (const std::string& s : scenes) {
    reg("pipeline/mugshot/" + s, bench::BM_RecognizeScene, s, tiny);
    reg("pipeline/tutorial/" + s, bench::BM_TutorialPipeline, s, tiny);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
