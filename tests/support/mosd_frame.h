// A labelled frame of the Object Segmentation Database (mOSD), as the
// segmentation tests read it: the organized scene and each ground-truth
// object's points (label / 10 for labels >= 20, finite points only), and
// the best overlap (IoU) of an object with returned clusters.
#pragma once

#include <pcl/common/io.h>
#include <pcl/io/pcd_io.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <vector>

#include "mugshot/core/segmentation.h"

namespace mugshot::testing {

struct MosdFrame {
  Cloud scene;
  std::map<int, std::set<int>> objects;  // object id -> input indices
};

// False when the file cannot be read.
inline bool LoadMosdFrame(const std::filesystem::path& path, MosdFrame* out) {
  pcl::PointCloud<pcl::PointXYZRGBL> labelled;
  if (pcl::io::loadPCDFile(path.string(), labelled) != 0) return false;
  pcl::copyPointCloud(labelled, out->scene);
  out->objects.clear();
  for (std::size_t i = 0; i < labelled.size(); ++i) {
    const auto& p = labelled[i];
    if (std::isfinite(p.z) && p.label >= 20) {
      out->objects[p.label / 10].insert(static_cast<int>(i));
    }
  }
  return true;
}

// The best IoU of `points` with one of `clusters` (0 if none touches it);
// *which is that cluster's index (-1 if none).
inline double BestIou(const std::set<int>& points,
                      const std::vector<ObjectCluster>& clusters,
                      int* which = nullptr) {
  double best = 0;
  int best_index = -1;
  for (std::size_t c = 0; c < clusters.size(); ++c) {
    int inter = 0;
    for (int i : clusters[c].indices) inter += static_cast<int>(points.count(i));
    const double iou = static_cast<double>(inter) /
                       (points.size() + clusters[c].indices.size() - inter);
    if (iou > best) {
      best = iou;
      best_index = static_cast<int>(c);
    }
  }
  if (which != nullptr) *which = best_index;
  return best;
}

}  // namespace mugshot::testing
