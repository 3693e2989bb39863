// Shared helpers of the mugshot benchmarks: where the data lives, the --tiny
// switch, and loaders for the real sensor data. Benchmarks register their
// cases at run time (after parsing --tiny) so that the CI smoke run can use
// small inputs with the same code paths.
#pragma once

#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#ifndef MUGSHOT_DATA_DIR
#define MUGSHOT_DATA_DIR "../shared/data"
#endif

namespace mugshot::bench {

inline std::string DataDir() {
  if (const char* env = std::getenv("MUGSHOT_DATA_DIR"); env && *env) {
    return env;
  }
  return MUGSHOT_DATA_DIR;
}

inline bool HaveData(const std::string& sub) {
  return std::filesystem::exists(std::filesystem::path(DataDir()) / sub);
}

// Removes --tiny from argv (Google Benchmark rejects unknown flags) and
// reports whether it was present.
inline bool ConsumeTinyFlag(int* argc, char** argv) {
  bool tiny = false;
  int out = 1;
  for (int i = 1; i < *argc; ++i) {
    if (std::strcmp(argv[i], "--tiny") == 0) {
      tiny = true;
    } else {
      argv[out++] = argv[i];
    }
  }
  *argc = out;
  if (const char* env = std::getenv("MUGSHOT_BENCH_TINY"); env && *env == '1') {
    tiny = true;
  }
  return tiny;
}

// Sorted so that every run sees the same order.
inline std::vector<std::string> ListFiles(const std::string& dir,
                                          const std::string& suffix) {
  std::vector<std::string> out;
  std::error_code ec;
  for (auto it = std::filesystem::recursive_directory_iterator(dir, ec);
       !ec && it != std::filesystem::recursive_directory_iterator();
       it.increment(ec)) {
    const std::string p = it->path().string();
    if (p.size() >= suffix.size() &&
        p.compare(p.size() - suffix.size(), suffix.size(), suffix) == 0) {
      out.push_back(p);
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// A labelled VFH-kitchen cluster (label = folder name).
struct KitchenCluster {
  std::string label;
  std::string path;
  pcl::PointCloud<pcl::PointXYZRGB>::Ptr cloud;
};

inline std::vector<KitchenCluster> LoadKitchenClusters(std::size_t max_count) {
  std::vector<KitchenCluster> out;
  const std::string dir = DataDir() + "/vfh-kitchen";
  for (const std::string& p : ListFiles(dir, "_nxyz.pcd")) {
    if (out.size() >= max_count) break;
    KitchenCluster c;
    c.path = p;
    c.label = std::filesystem::path(p).parent_path().filename().string();
    c.cloud.reset(new pcl::PointCloud<pcl::PointXYZRGB>);
    if (pcl::io::loadPCDFile(p, *c.cloud) != 0 || c.cloud->empty()) continue;
    out.push_back(std::move(c));
  }
  return out;
}

// PCL's reference VFH descriptors of the kitchen clusters, each scaled to
// sum 1 with a small floor (as DescriptorOptions::vfh_epsilon does), so KL
// stays finite.
inline std::vector<std::vector<float>> LoadKitchenVfh(float eps = 1e-6f) {
  std::vector<std::vector<float>> out;
  const std::string dir = DataDir() + "/vfh-kitchen";
  for (const std::string& p : ListFiles(dir, "_nxyz_vfh.pcd")) {
    pcl::PointCloud<pcl::VFHSignature308> sig;
    if (pcl::io::loadPCDFile(p, sig) != 0 || sig.empty()) continue;
    std::vector<float> h(308);
    double sum = 0;
    for (int i = 0; i < 308; ++i) {
      h[i] = std::max(0.0f, sig[0].histogram[i]);
      sum += h[i];
    }
    if (sum <= 0) continue;
    double total = 0;
    for (float& v : h) {
      v = static_cast<float>(v / sum + eps);
      total += v;
    }
    for (float& v : h) v = static_cast<float>(v / total);
    out.push_back(std::move(h));
  }
  return out;
}

}  // namespace mugshot::bench
