# Tests for mugshot::sim (owned by its implementer).
mugshot_add_test(sim_test
  SOURCES
    mesh_test.cc
    render_test.cc
    scene_test.cc
    dataset_test.cc
  LIBS mugshot::sim pcl_io nlohmann_json::nlohmann_json
  LABELS sim
  # Whole data sets rendered twice or more (1-3 min each under ASan); the
  # other render and dataset cases run the same code under it.
  ASAN_EXCLUDE RenderTest.SameSeedSameBytesDifferentSeedDifferent
               DatasetTest.SingleObjectViewsWithConsistentGroundTruth
               SceneTest.EveryPaperObjectRendersAtItsSize)
