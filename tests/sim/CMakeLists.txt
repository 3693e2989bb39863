# Tests for mugshot::sim (owned by its implementer).
mugshot_add_test(sim_test
  SOURCES
    mesh_test.cc
    render_test.cc
    scene_test.cc
    dataset_test.cc
  LIBS mugshot::sim pcl_io nlohmann_json::nlohmann_json
  LABELS sim)
