# mugshot::core - segmentation, descriptors, metrics, kNN index and the
# meta-classifier. PCL is PUBLIC because cloud.h exposes pcl::PointCloud;
# FLANN is PRIVATE (only src/index_kdtree.cc includes it).
add_library(mugshot_core
  src/descriptor.cc
  src/metrics.cc
  src/segmentation.cc
  src/voxel_grid.cc
  src/plane_frame.cc
  src/plane_candidates.cc
  src/plane_ransac.cc
  src/segment_voxels.cc
  src/organized_planes.cc
  src/segment_organized.cc
  src/descriptors.cc
  src/color_histogram.cc
  src/geometry.cc
  src/normals.cc
  src/vfh.cc
  src/voxel_centroids.cc
  src/planar.cc
  src/scene_refine.cc
  src/index.cc
  src/index_clusters.cc
  src/index_exact.cc
  src/index_kdtree.cc
  src/index_kernels.cc
  src/index_rows.cc
  src/classifier.cc
  src/calibrate.cc
  src/color_table.cc
  src/geometry_spread.cc
  src/prepared_snapshot.cc
  src/pipeline.cc
  src/cluster_filter.cc
  src/flying_pixels.cc
  src/crease_split.cc
  src/occlusion_join.cc
  src/view_folds.cc
)
add_library(mugshot::core ALIAS mugshot_core)
target_include_directories(mugshot_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(mugshot_core
  PUBLIC mugshot::pcl Eigen3::Eigen
  PRIVATE mugshot::flann nlohmann_json::nlohmann_json Threads::Threads)
target_compile_options(mugshot_core PRIVATE -Wall -Wextra)

# ModelSet::SavePrepared snapshots (the index's lists and the calibrations,
# persisted by mugshotd) are valid only for the code that computed them: they
# carry a hash of that code, and a snapshot of other code is recomputed. The
# hash covers every source of this target and every header of core (its
# src/ and its public include/), derived rather than listed so that a new
# file cannot be left out; a change anywhere in core recomputes the
# snapshots once at the next start, which costs seconds, where a stale one
# would classify with another version's calibration.
# CMAKE_CONFIGURE_DEPENDS re-runs the hash when one of the files changes.
# Only prepared_snapshot.cc, which writes and checks the hash, is compiled
# with it, so a change elsewhere recompiles that one file.
get_target_property(_mugshot_prepared_sources mugshot_core SOURCES)
file(GLOB _mugshot_prepared_headers CONFIGURE_DEPENDS
  RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
  ${CMAKE_CURRENT_SOURCE_DIR}/src/*.h
  ${CMAKE_CURRENT_SOURCE_DIR}/include/mugshot/core/*.h)
list(APPEND _mugshot_prepared_sources ${_mugshot_prepared_headers})
list(SORT _mugshot_prepared_sources)
set(_mugshot_prepared_hash "")
foreach(_f IN LISTS _mugshot_prepared_sources)
  file(SHA256 "${CMAKE_CURRENT_SOURCE_DIR}/${_f}" _h)
  string(APPEND _mugshot_prepared_hash "${_f}:${_h};")
endforeach()
string(SHA256 _mugshot_prepared_hash "${_mugshot_prepared_hash}")
string(SUBSTRING "${_mugshot_prepared_hash}" 0 16 _mugshot_prepared_hash)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${_mugshot_prepared_sources})
set_source_files_properties(src/prepared_snapshot.cc PROPERTIES COMPILE_DEFINITIONS
  "MUGSHOT_PREPARED_CODE=\"${_mugshot_prepared_hash}\"")

add_subdirectory(wire)
add_subdirectory(sim)
