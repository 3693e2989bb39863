// PCL's segmenters run beside the server by `mugshot eval --segmentation`
// (seg_baselines.h).
#include "seg_baselines.h"

#include <pcl/filters/voxel_grid.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/lccp_segmentation.h>
#include <pcl/segmentation/region_growing_rgb.h>
#include <pcl/segmentation/sac_segmentation.h>
#include <pcl/segmentation/supervoxel_clustering.h>

#include <cmath>
#include <map>
#include <memory>

namespace mugshot::cli {
namespace {

using PointT = pcl::PointXYZRGBA;
using CloudT = pcl::PointCloud<PointT>;

CloudT::Ptr ToPcl(const FramePoints& f) {
  auto cloud = std::make_shared<CloudT>();
  cloud->width = static_cast<uint32_t>(f.width);
  cloud->height = static_cast<uint32_t>(f.height);
  cloud->is_dense = false;
  cloud->resize(static_cast<std::size_t>(f.width) * f.height);
  for (std::size_t i = 0; i < cloud->size(); ++i) {
    PointT& p = (*cloud)[i];
    p.x = f.xyz[3 * i];
    p.y = f.xyz[3 * i + 1];
    p.z = f.xyz[3 * i + 2];
    p.r = f.rgb[3 * i];
    p.g = f.rgb[3 * i + 1];
    p.b = f.rgb[3 * i + 2];
    p.a = 255;
  }
  return cloud;
}

bool Finite(const PointT& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// The finite points and their positions in the frame.
CloudT::Ptr FinitePoints(const CloudT& frame, std::vector<int>* where) {
  auto out = std::make_shared<CloudT>();
  for (std::size_t i = 0; i < frame.size(); ++i) {
    if (!Finite(frame[i])) continue;
    out->push_back(frame[i]);
    where->push_back(static_cast<int>(i));
  }
  return out;
}

// Each finite frame point takes the segment of its nearest voxel centroid.
std::vector<std::vector<int>> MapVoxelSegments(
    const CloudT& finite, const std::vector<int>& where,
    const CloudT::Ptr& voxels, const std::vector<pcl::PointIndices>& segments) {
  std::vector<int> voxel_segment(voxels->size(), -1);
  for (std::size_t c = 0; c < segments.size(); ++c) {
    for (int i : segments[c].indices) voxel_segment[i] = static_cast<int>(c);
  }
  pcl::KdTreeFLANN<PointT> nearest;
  nearest.setInputCloud(voxels);
  std::vector<std::vector<int>> out(segments.size());
  std::vector<int> k(1);
  std::vector<float> d(1);
  for (std::size_t i = 0; i < finite.size(); ++i) {
    if (nearest.nearestKSearch(finite[i], 1, k, d) < 1) continue;
    const int c = voxel_segment[k[0]];
    if (c >= 0) out[c].push_back(where[i]);
  }
  return out;
}

std::vector<std::vector<int>> Euclidean(const CloudT& frame) {
  std::vector<int> where;
  CloudT::Ptr finite = FinitePoints(frame, &where);
  if (finite->empty()) return {};
  auto voxels = std::make_shared<CloudT>();
  pcl::VoxelGrid<PointT> grid;
  grid.setInputCloud(finite);
  grid.setLeafSize(0.01f, 0.01f, 0.01f);
  grid.filter(*voxels);

  // Planes off while 30 % of the voxels remain; `rest` maps the remaining
  // cloud to voxel indices.
  auto remaining = std::make_shared<CloudT>(*voxels);
  std::vector<int> rest(voxels->size());
  for (std::size_t i = 0; i < rest.size(); ++i) rest[i] = static_cast<int>(i);
  pcl::SACSegmentation<PointT> sac;
  sac.setOptimizeCoefficients(true);
  sac.setModelType(pcl::SACMODEL_PLANE);
  sac.setMethodType(pcl::SAC_RANSAC);
  sac.setMaxIterations(100);
  sac.setDistanceThreshold(0.02);
  while (remaining->size() > 0.3 * voxels->size()) {
    pcl::PointIndices inliers;
    pcl::ModelCoefficients coefficients;
    sac.setInputCloud(remaining);
    sac.segment(inliers, coefficients);
    if (inliers.indices.empty()) break;
    std::vector<char> in(remaining->size(), 0);
    for (int i : inliers.indices) in[i] = 1;
    auto next = std::make_shared<CloudT>();
    std::vector<int> next_rest;
    for (std::size_t i = 0; i < remaining->size(); ++i) {
      if (in[i]) continue;
      next->push_back((*remaining)[i]);
      next_rest.push_back(rest[i]);
    }
    remaining = next;
    rest = std::move(next_rest);
  }
  if (remaining->empty()) return {};
  auto tree = std::make_shared<pcl::search::KdTree<PointT>>();
  tree->setInputCloud(remaining);
  std::vector<pcl::PointIndices> clusters;
  pcl::EuclideanClusterExtraction<PointT> ec;
  ec.setClusterTolerance(0.02);
  ec.setMinClusterSize(100);
  ec.setMaxClusterSize(25000);
  ec.setSearchMethod(tree);
  ec.setInputCloud(remaining);
  ec.extract(clusters);

  // Clusters as voxel indices, then each frame point takes the cluster of
  // its nearest voxel centroid.
  for (pcl::PointIndices& c : clusters) {
    for (int& i : c.indices) i = rest[i];
  }
  return MapVoxelSegments(*finite, where, voxels, clusters);
}

std::vector<std::vector<int>> Lccp(const CloudT& frame) {
  std::vector<int> where;
  CloudT::Ptr finite = FinitePoints(frame, &where);
  if (finite->size() < 10) return {};
  constexpr float kVoxel = 0.0075f, kSeed = 0.03f;
  pcl::SupervoxelClustering<PointT> super(kVoxel, kSeed);
  super.setUseSingleCameraTransform(false);
  super.setInputCloud(finite);
  super.setColorImportance(0.0f);
  super.setSpatialImportance(1.0f);
  super.setNormalImportance(4.0f);
  std::map<uint32_t, pcl::Supervoxel<PointT>::Ptr> supervoxels;
  super.extract(supervoxels);
  if (supervoxels.empty()) return {};
  std::multimap<uint32_t, uint32_t> adjacency;
  super.getSupervoxelAdjacency(adjacency);

  pcl::LCCPSegmentation<PointT> lccp;
  lccp.setConcavityToleranceThreshold(10.0f);
  lccp.setSanityCheck(false);
  lccp.setSmoothnessCheck(true, kVoxel, kSeed, 0.1f);
  lccp.setKFactor(0);
  lccp.setInputSupervoxels(supervoxels, adjacency);
  lccp.setMinSegmentSize(0);
  lccp.segment();
  pcl::PointCloud<pcl::PointXYZL>::Ptr labelled = super.getLabeledCloud();
  lccp.relabelCloud(*labelled);

  std::map<uint32_t, std::vector<int>> segments;
  for (std::size_t i = 0; i < labelled->size() && i < where.size(); ++i) {
    const uint32_t l = (*labelled)[i].label;
    if (l != 0) segments[l].push_back(where[i]);
  }
  std::vector<std::vector<int>> out;
  for (auto& [label, indices] : segments) {
    (void)label;
    out.push_back(std::move(indices));
  }
  return out;
}

std::vector<std::vector<int>> RegionGrowingRgb(const CloudT& frame) {
  std::vector<int> where;
  CloudT::Ptr finite = FinitePoints(frame, &where);
  if (finite->size() < 10) return {};
  auto voxels = std::make_shared<CloudT>();
  pcl::VoxelGrid<PointT> grid;
  grid.setInputCloud(finite);
  grid.setLeafSize(0.005f, 0.005f, 0.005f);
  grid.filter(*voxels);
  auto tree = std::make_shared<pcl::search::KdTree<PointT>>();
  pcl::RegionGrowingRGB<PointT> rg;
  rg.setInputCloud(voxels);
  rg.setSearchMethod(tree);
  rg.setDistanceThreshold(0.01f);
  rg.setPointColorThreshold(6.0f);
  rg.setRegionColorThreshold(5.0f);
  rg.setMinClusterSize(50);
  std::vector<pcl::PointIndices> segments;
  rg.extract(segments);
  return MapVoxelSegments(*finite, where, voxels, segments);
}

}  // namespace

std::string SegBaselineName(SegBaseline b) {
  switch (b) {
    case SegBaseline::kEuclidean:
      return "PCL Euclidean clusters (tutorial)";
    case SegBaseline::kLccp:
      return "PCL LCCP on supervoxels";
    case SegBaseline::kRegionGrowingRgb:
      return "PCL RegionGrowingRGB";
  }
  return "?";
}

std::vector<std::vector<int>> SegmentWithPcl(SegBaseline method,
                                             const FramePoints& frame) {
  if (frame.width <= 0 || frame.height <= 0) return {};
  CloudT::Ptr cloud = ToPcl(frame);
  switch (method) {
    case SegBaseline::kEuclidean:
      return Euclidean(*cloud);
    case SegBaseline::kLccp:
      return Lccp(*cloud);
    case SegBaseline::kRegionGrowingRgb:
      return RegionGrowingRgb(*cloud);
  }
  return {};
}

}  // namespace mugshot::cli
