// kNN top-10 over N stored views: mugshot::VfhIndex against FLANN's linear
// search with the matching distance, in the same process. Views are
// perturbations of PCL's real VFH descriptors (vfh-kitchen) when present,
// random normalised histograms otherwise; fixed seeds either way.
// knn/mugshot runs the index's default approximate search (the clustered
// lists), knn/mugshot_kdtree the same index with Options::Approximate::kKdTree
// (only at sizes above exact_search_max, where the two differ).
// Counters: recall@10 of each searcher against an exact scan with
// mugshot::HistogramDistance (ties make FLANN's recall slightly < 1 at most).
#include <benchmark/benchmark.h>
#include <flann/flann.hpp>

#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <unordered_set>

#include "bench_common.h"
#include "mugshot/core/classifier.h"
#include "mugshot/core/descriptor.h"
#include "mugshot/core/index.h"
#include "mugshot/core/metrics.h"

namespace mugshot::bench {
namespace {

constexpr int kDim = kVfhBins;
constexpr std::size_t kK = 10;

// N views plus Q queries, row-major, each row summing to 1.
struct Dataset {
  std::size_t n = 0;
  std::size_t q = 0;
  std::vector<float> views;    // n * kDim
  std::vector<float> queries;  // q * kDim
  std::unique_ptr<VfhIndex> index;
  // The same views in a kKdTree index, built by the first kd-tree case.
  std::unique_ptr<VfhIndex> kdtree_index;
  // Exact top-k ids per metric and query.
  std::map<Metric, std::vector<std::vector<int64_t>>> exact;
};

void Perturb(const std::vector<float>& base, std::mt19937& rng, float sigma,
             float* out) {
  std::normal_distribution<float> noise(0.0f, sigma);
  double sum = 0;
  for (int i = 0; i < kDim; ++i) {
    out[i] = base[i] * std::exp(noise(rng)) + 1e-6f;
    sum += out[i];
  }
  for (int i = 0; i < kDim; ++i) out[i] = static_cast<float>(out[i] / sum);
}

void RandomHistogram(std::mt19937& rng, float* out) {
  std::gamma_distribution<float> g(0.3f, 1.0f);
  double sum = 0;
  for (int i = 0; i < kDim; ++i) {
    out[i] = g(rng) + 1e-6f;
    sum += out[i];
  }
  for (int i = 0; i < kDim; ++i) out[i] = static_cast<float>(out[i] / sum);
}

std::vector<int64_t> ExactTopK(const Dataset& d, const float* query,
                               Metric m) {
  std::vector<std::pair<float, int64_t>> all(d.n);
  for (std::size_t i = 0; i < d.n; ++i) {
    all[i] = {HistogramDistance(m, query, &d.views[i * kDim], kDim),
              static_cast<int64_t>(i)};
  }
  std::partial_sort(all.begin(), all.begin() + kK, all.end());
  std::vector<int64_t> ids;
  for (std::size_t i = 0; i < kK; ++i) ids.push_back(all[i].second);
  return ids;
}

double Recall(const std::vector<int64_t>& exact,
              const std::vector<int64_t>& got) {
  std::unordered_set<int64_t> e(exact.begin(), exact.end());
  int hit = 0;
  for (int64_t id : got) hit += e.count(id) ? 1 : 0;
  return static_cast<double>(hit) / exact.size();
}

// An index over d's views (ids 0..n-1); aborts when an Add fails.
std::unique_ptr<VfhIndex> MakeIndex(const Dataset& d,
                                    const VfhIndex::Options& options) {
  auto index = std::make_unique<VfhIndex>(kDim, options);
  for (std::size_t i = 0; i < d.n; ++i) {
    std::vector<float> v(&d.views[i * kDim], &d.views[(i + 1) * kDim]);
    Status s = index->Add(static_cast<int64_t>(i), v);
    if (!s.ok()) {
      std::fprintf(stderr, "VfhIndex::Add failed: %s\n", s.ToString().c_str());
      std::abort();
    }
  }
  return index;
}

// One dataset alive at a time: the cases are registered size-major, so the
// 100k views (~120 MB per copy) are built once and freed before nothing else
// needs them.
Dataset& GetDataset(std::size_t n, std::size_t q) {
  static std::unique_ptr<Dataset> current;
  if (current && current->n == n && current->q == q) return *current;
  current.reset();
  auto d = std::make_unique<Dataset>();
  d->n = n;
  d->q = q;
  d->views.resize(n * kDim);
  d->queries.resize(q * kDim);
  std::mt19937 rng(20240605u + static_cast<unsigned>(n));
  static const std::vector<std::vector<float>> real =
      HaveData("vfh-kitchen") ? LoadKitchenVfh() : std::vector<std::vector<float>>{};
  for (std::size_t i = 0; i < n; ++i) {
    if (real.empty()) {
      RandomHistogram(rng, &d->views[i * kDim]);
    } else {
      Perturb(real[i % real.size()], rng, 0.5f, &d->views[i * kDim]);
    }
  }
  for (std::size_t i = 0; i < q; ++i) {
    if (real.empty()) {
      RandomHistogram(rng, &d->queries[i * kDim]);
    } else {
      Perturb(real[(i * 7) % real.size()], rng, 0.5f, &d->queries[i * kDim]);
    }
  }
  d->index = MakeIndex(*d, VfhIndex::Options());
  for (Metric m : {Metric::kChi2, Metric::kKL, Metric::kL2}) {
    auto& e = d->exact[m];
    for (std::size_t i = 0; i < q; ++i) {
      e.push_back(ExactTopK(*d, &d->queries[i * kDim], m));
    }
  }
  current = std::move(d);
  return *current;
}

void BM_VfhIndex(benchmark::State& state, std::size_t n, std::size_t q,
                 Metric m, VfhIndex::Options::Approximate approximate) {
  Dataset& d = GetDataset(n, q);
  VfhIndex* index = d.index.get();
  if (approximate == VfhIndex::Options::Approximate::kKdTree) {
    if (!d.kdtree_index) {
      VfhIndex::Options options;
      options.approximate = approximate;
      d.kdtree_index = MakeIndex(d, options);
    }
    index = d.kdtree_index.get();
  }
  std::vector<std::vector<float>> queries;
  for (std::size_t i = 0; i < q; ++i) {
    queries.emplace_back(&d.queries[i * kDim], &d.queries[(i + 1) * kDim]);
  }
  // Recall first, outside the timed loop; it also triggers any lazy build.
  double recall = 0;
  for (std::size_t i = 0; i < q; ++i) {
    auto r = index->Search(queries[i], kK, m);
    if (!r.ok()) {
      state.SkipWithError(r.status().ToString().c_str());
      return;
    }
    std::vector<int64_t> ids;
    for (const Neighbor& nb : *r) ids.push_back(nb.id);
    recall += Recall(d.exact[m][i], ids);
  }
  std::size_t i = 0;
  for (auto _ : state) {
    auto r = index->Search(queries[i], kK, m);
    benchmark::DoNotOptimize(r);
    i = (i + 1) % q;
  }
  state.counters["recall@10"] = recall / q;
  state.counters["views"] = static_cast<double>(n);
}

// FLANN's KL_Divergence is sum a ln(a / b) with a the *stored* row (its
// linear search calls distance(dataset[i], query)); mugshot's KL has the
// query first, so the baseline swaps the arguments to rank the same way.
struct QueryFirstKL {
  using is_kdtree_distance = bool;
  using ElementType = float;
  using ResultType = float;
  template <typename It1, typename It2>
  ResultType operator()(It1 stored, It2 query, std::size_t size,
                        ResultType worst = -1) const {
    return flann::KL_Divergence<float>()(query, stored, size, worst);
  }
  template <typename U, typename V>
  ResultType accum_dist(const U& a, const V& b, int) const {
    return flann::KL_Divergence<float>().accum_dist(b, a, 0);
  }
};

template <typename Dist>
void RunFlann(benchmark::State& state, Dataset& d, Metric m) {
  flann::Matrix<float> data(d.views.data(), d.n, kDim);
  flann::Index<Dist> index(data, flann::LinearIndexParams(), Dist());
  index.buildIndex();
  flann::SearchParams params;
  params.cores = 1;
  std::vector<int> idx(kK);
  std::vector<float> dist(kK);
  flann::Matrix<int> indices(idx.data(), 1, kK);
  flann::Matrix<float> dists(dist.data(), 1, kK);
  double recall = 0;
  for (std::size_t i = 0; i < d.q; ++i) {
    flann::Matrix<float> query(&d.queries[i * kDim], 1, kDim);
    index.knnSearch(query, indices, dists, kK, params);
    recall += Recall(d.exact[m][i], std::vector<int64_t>(idx.begin(), idx.end()));
  }
  std::size_t i = 0;
  for (auto _ : state) {
    flann::Matrix<float> query(&d.queries[i * kDim], 1, kDim);
    index.knnSearch(query, indices, dists, kK, params);
    benchmark::DoNotOptimize(idx.data());
    i = (i + 1) % d.q;
  }
  state.counters["recall@10"] = recall / d.q;
  state.counters["views"] = static_cast<double>(d.n);
}

void BM_FlannLinear(benchmark::State& state, std::size_t n, std::size_t q,
                    Metric m) {
  Dataset& d = GetDataset(n, q);
  switch (m) {
    case Metric::kChi2:
      RunFlann<flann::ChiSquareDistance<float>>(state, d, m);
      break;
    case Metric::kKL:
      RunFlann<QueryFirstKL>(state, d, m);
      break;
    default:
      RunFlann<flann::L2<float>>(state, d, m);
      break;
  }
}

// Cold-start bulk load in process: ModelSet::Add of n views (12 objects,
// ids ascending as the database streams them) into an empty set, i.e. what
// mugshotd's LoadModels does after the SQLite read. Per iteration: a fresh
// set. No baseline in process (the old per-Add re-summing is gone); the
// load generator's cold.serving_ms is the end-to-end figure.
std::vector<ModelSet::View> MakeViews(const Dataset& d, std::size_t n) {
  std::vector<ModelSet::View> views(n);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (std::size_t i = 0; i < n; ++i) {
    ModelSet::View& v = views[i];
    v.id = static_cast<int64_t>(i + 1);
    v.object = "object_" + std::to_string(i % 12);
    v.descriptor.vfh.assign(&d.views[i * kDim], &d.views[(i + 1) * kDim]);
    v.descriptor.geometry.height_m = 0.1f + 0.01f * (i % 12) + 0.002f * u(rng);
    v.descriptor.geometry.major_m = 0.08f + 0.002f * u(rng);
    v.descriptor.geometry.minor_m = 0.06f + 0.002f * u(rng);
    v.descriptor.geometry.plane_known = true;
    v.descriptor.range_m = 1.0f;
    v.descriptor.color.assign(48, 1.0f / 16.0f);
  }
  return views;
}

void BM_ModelSetLoad(benchmark::State& state, std::size_t n) {
  Dataset& d = GetDataset(n, 1);
  const std::vector<ModelSet::View> views = MakeViews(d, n);
  for (auto _ : state) {
    ModelSet models;
    for (const ModelSet::View& v : views) {
      ModelSet::View copy = v;
      if (!models.Add(std::move(copy)).ok()) state.SkipWithError("Add failed");
    }
    benchmark::DoNotOptimize(models.size());
  }
  state.counters["views"] = static_cast<double>(n);
}

// The first Classify after a change: it runs the leave-one-out calibration
// (<= 1000 sampled views, each needing its VFH-nearest same-object and
// other-object views) and then one query, default options (chi2, all
// stages). Per iteration the set is changed (one view removed and re-added,
// untimed) so the calibration cache is invalidated.
void BM_ModelSetFirstClassify(benchmark::State& state, std::size_t n) {
  Dataset& d = GetDataset(n, 1);
  std::vector<ModelSet::View> views = MakeViews(d, n);
  ModelSet models;
  for (const ModelSet::View& v : views) {
    if (!models.Add(v).ok()) {
      state.SkipWithError("Add failed");
      return;
    }
  }
  ViewDescriptor query = views[n / 2].descriptor;
  ClassifyOptions opt;
  for (auto _ : state) {
    state.PauseTiming();
    if (!models.RemoveView(views[0].id).ok() || !models.Add(views[0]).ok()) {
      state.SkipWithError("RemoveView/Add failed");
      return;
    }
    state.ResumeTiming();
    auto r = models.Classify(query, opt);
    if (!r.ok()) state.SkipWithError(r.status().ToString().c_str());
    benchmark::DoNotOptimize(r);
  }
  state.counters["views"] = static_cast<double>(n);
}

}  // namespace
}  // namespace mugshot::bench

int main(int argc, char** argv) {
  using namespace mugshot;  // NOLINT: a .cc main
  const bool tiny = bench::ConsumeTinyFlag(&argc, argv);
  const std::vector<std::size_t> sizes =
      tiny ? std::vector<std::size_t>{200}
           : std::vector<std::size_t>{1000, 10000, 100000};
  for (std::size_t n : sizes) {
    // The exact ground truth costs q * n distance evaluations per metric.
    const std::size_t q = tiny ? 5 : (n >= 100000 ? 40 : 100);
    for (Metric m : {Metric::kChi2, Metric::kKL, Metric::kL2}) {
      const std::string suffix =
          std::string(MetricName(m)) + "/" + std::to_string(n);
      benchmark::RegisterBenchmark(("knn/mugshot/" + suffix).c_str(),
                                   bench::BM_VfhIndex, n, q, m,
                                   VfhIndex::Options::Approximate::kClusters)
          ->Unit(benchmark::kMicrosecond);
      if (n > VfhIndex::Options().exact_search_max) {
        benchmark::RegisterBenchmark(
            ("knn/mugshot_kdtree/" + suffix).c_str(), bench::BM_VfhIndex, n, q,
            m, VfhIndex::Options::Approximate::kKdTree)
            ->Unit(benchmark::kMicrosecond);
      }
      benchmark::RegisterBenchmark(("knn/flann_linear/" + suffix).c_str(),
                                   bench::BM_FlannLinear, n, q, m)
          ->Unit(benchmark::kMicrosecond);
    }
  }
  const std::size_t load_n = tiny ? 200 : 100000;
  benchmark::RegisterBenchmark(
      ("model/load/" + std::to_string(load_n)).c_str(), bench::BM_ModelSetLoad,
      load_n)
      ->Unit(benchmark::kMillisecond);
  for (std::size_t n : tiny ? std::vector<std::size_t>{200}
                            : std::vector<std::size_t>{10000, 100000}) {
    benchmark::RegisterBenchmark(
        ("model/first_classify/" + std::to_string(n)).c_str(),
        bench::BM_ModelSetFirstClassify, n)
        ->Unit(benchmark::kMillisecond);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
