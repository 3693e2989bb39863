// The plain recognisers `mugshot eval` runs beside the server on the same
// split (eval_internal.h): PCL's tutorial method on PCL's own descriptors,
// and the baselines of baselines.h on descriptors computed here.
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "baselines.h"
#include "eval_internal.h"
#include "report.h"

namespace mugshot::cli::internal {
namespace {

namespace fs = std::filesystem;

// The 308-bin descriptor PCL wrote beside a cluster (`x.pcd` ->
// `x_vfh.pcd`, one point with a `vfh` field, ASCII), or nullopt.
std::optional<std::vector<float>> ReadPclVfh(const std::string& cluster) {
  fs::path p(cluster);
  p.replace_filename(p.stem().string() + "_vfh.pcd");
  std::ifstream in(p);
  if (!in) return std::nullopt;
  std::string line;
  bool has_vfh = false;
  while (std::getline(in, line)) {
    if (line.rfind("FIELDS", 0) == 0) has_vfh = line.find("vfh") != line.npos;
    if (line.rfind("DATA", 0) == 0) {
      if (line.find("ascii") == line.npos) return std::nullopt;
      break;
    }
  }
  if (!has_vfh) return std::nullopt;
  std::vector<float> h;
  float v = 0;
  while (h.size() < 308 && in >> v) h.push_back(v);
  if (h.size() != 308) return std::nullopt;
  return h;
}

}  // namespace

// Single-object samples of non-held-out objects train it, as they train
// the server.
std::optional<BaselineEntry> PclTutorialBaseline(
    const std::vector<Sample>& train, const std::vector<int>& train_index,
    const std::vector<Sample>& test, const std::set<std::string>& holdout,
    bool leave_one_out) {
  std::vector<std::pair<std::string, std::vector<float>>> db;
  std::vector<int> db_sample;
  for (int i : train_index) {
    if (auto h = ReadPclVfh(train[i].file)) {
      db.emplace_back(train[i].objects[0].label, std::move(*h));
      db_sample.push_back(i);
    }
  }
  Tally t;
  int n = 0;
  for (size_t si = 0; si < test.size() && !db.empty(); ++si) {
    const Sample& s = test[si];
    if (!s.single_object() || s.objects[0].distractor) continue;
    auto q = ReadPclVfh(s.file);
    if (!q) continue;
    double best = std::numeric_limits<double>::infinity();
    std::string pred = kMissed;
    for (size_t j = 0; j < db.size(); ++j) {
      if (leave_one_out && db_sample[j] == static_cast<int>(si)) {
        continue;
      }
      const double d = ChiSquare(*q, db[j].second);
      if (d < best) {
        best = d;
        pred = db[j].first;
      }
    }
    t.Add(s.objects[0].label, pred, holdout.count(s.objects[0].label) > 0,
          false);
    ++n;
  }
  if (n > 0) {
    return BaselineEntry{"PCL tutorial: PCL's VFH (`*_vfh.pcd`), chi2, 1-NN", n,
                         t.accuracy(), t.mean_recognition(holdout)};
  }
  return std::nullopt;
}

std::vector<BaselineEntry> PlainBaselines(
    const std::vector<Sample>& train, const std::vector<int>& train_index,
    const std::vector<BaselineFeatures>& train_features,
    const std::vector<Sample>& test,
    const std::vector<BaselineFeatures>& test_features,
    const std::set<std::string>& holdout, bool leave_one_out) {
  std::vector<BaselineEntry> plain_baselines;
  struct Kind {
    const char* method;
    const std::vector<float> BaselineFeatures::*field;
  };
  for (const Kind& kind :
       {Kind{"PCL's VFH (pcl::VFHEstimation, 3 cm normals), chi2, 1-NN",
             &BaselineFeatures::pcl_vfh},
        Kind{"RGB histogram (16 bins per channel), chi2, 1-NN",
             &BaselineFeatures::color}}) {
    Tally t;
    int n = 0;
    for (size_t si = 0; si < test.size() && si < test_features.size(); ++si) {
      const Sample& s = test[si];
      if (!s.single_object() || s.objects[0].distractor) continue;
      const std::vector<float>& q = test_features[si].*kind.field;
      if (q.empty()) continue;
      double best = std::numeric_limits<double>::infinity();
      std::string pred = kMissed;
      for (size_t j = 0; j < train_features.size(); ++j) {
        if (leave_one_out && train_index[j] == static_cast<int>(si)) {
          continue;
        }
        const std::vector<float>& m = train_features[j].*kind.field;
        if (m.size() != q.size()) continue;
        const double d = ChiSquare(q, m);
        if (d < best) {
          best = d;
          pred = train[train_index[j]].objects[0].label;
        }
      }
      t.Add(s.objects[0].label, pred, holdout.count(s.objects[0].label) > 0,
            false);
      ++n;
    }
    if (n > 0) {
      plain_baselines.push_back(BaselineEntry{kind.method, n, t.accuracy(),
                                              t.mean_recognition(holdout)});
    }
  }
  return plain_baselines;
}

}  // namespace mugshot::cli::internal
