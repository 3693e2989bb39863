# Core library tests. Each file is owned by the engineer of the code it tests.
mugshot_add_test(metrics_test SOURCES metrics_test.cc LIBS mugshot::core)
mugshot_add_test(descriptors_test SOURCES descriptors_test.cc LIBS mugshot::core)
# The normals and the VFH with the caller's normals (core/src/normals.h,
# vfh.h, internal).
target_include_directories(descriptors_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src)
mugshot_add_test(segmentation_test SOURCES segmentation_test.cc LIBS mugshot::core)
mugshot_add_test(index_test SOURCES index_test.cc LIBS mugshot::core TSAN)
mugshot_add_test(classifier_test SOURCES classifier_test.cc LIBS mugshot::core
  TSAN)
mugshot_add_test(recognition_test SOURCES recognition_test.cc LIBS mugshot::core
  # 70 leave-one-out runs: RecognizeClusterAgreesWithClassify covers the
  # same path on the same data under ASan.
  ASAN_EXCLUDE KitchenRecognitionTest.LeaveOneViewOutBeatsThePclBaseline)
# Internal refinements of SegmentScene: core/src/scene_refine.h is private
# to mugshot_core (not installed), so only this test sees core/src.
mugshot_add_test(scene_refine_test SOURCES scene_refine_test.cc
  LIBS mugshot::core)
target_include_directories(scene_refine_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src)
# The convex hull (core/src/planar.h, internal).
mugshot_add_test(planar_test SOURCES planar_test.cc LIBS mugshot::core)
target_include_directories(planar_test PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
# The fork-join loop of the bulk passes (core/src/parallel.h, internal).
mugshot_add_test(parallel_test SOURCES parallel_test.cc LIBS mugshot::core TSAN)
target_include_directories(parallel_test PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
# classifier_test pins internal::BulkThreadsOverride to compare a serial
# calibration with a parallel one.
target_include_directories(classifier_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src)
# The clustered index's float kernels (core/src/index_kernels.h, internal).
mugshot_add_test(index_kernels_test SOURCES index_kernels_test.cc
  LIBS mugshot::core)
target_include_directories(index_kernels_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src)
# Pre-segmented clusters without their background, and the calibration's viewpoint
# folds (core/src/cluster_filter.h, view_folds.h, internal).
mugshot_add_test(cluster_filter_test SOURCES cluster_filter_test.cc
  LIBS mugshot::core)
target_include_directories(cluster_filter_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src ${PROJECT_SOURCE_DIR}/tests/support)
# Flying pixels at a mask's silhouette (core/src/flying_pixels.h, internal).
mugshot_add_test(flying_pixels_test SOURCES flying_pixels_test.cc
  LIBS mugshot::core)
target_include_directories(flying_pixels_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src ${PROJECT_SOURCE_DIR}/tests/support)
mugshot_add_test(view_folds_test SOURCES view_folds_test.cc LIBS mugshot::core)
target_include_directories(view_folds_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src)
# Touching and stacked objects split along concave creases
# (core/src/crease_split.h, internal).
mugshot_add_test(crease_split_test SOURCES crease_split_test.cc
  LIBS mugshot::core mugshot::sim
  # 60 rendered views through the whole segmentation (7 min under ASan);
  # the other crease-split cases run the same code under it.
  ASAN_EXCLUDE CreaseSplitTest.AHandledMugIsOneObjectFromEveryView)
target_include_directories(crease_split_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src ${PROJECT_SOURCE_DIR}/tests/support)
# Parts of one object split by an occluder in front, joined
# (core/src/occlusion_join.h, internal).
mugshot_add_test(occlusion_join_test SOURCES occlusion_join_test.cc
  LIBS mugshot::core)
target_include_directories(occlusion_join_test PRIVATE
  ${PROJECT_SOURCE_DIR}/core/src ${PROJECT_SOURCE_DIR}/tests/support)
# The annotated locks of ModelSet and VfhIndex (core/src/sync.h, internal).
mugshot_add_test(sync_test SOURCES sync_test.cc LIBS mugshot::core Threads::Threads
  TSAN)
target_include_directories(sync_test PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
