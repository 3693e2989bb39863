# mugshot - the command-line client. Unlike the library it may use PCL (to
# read .pcd/.ply) and the image libraries (16-bit depth PNG/TIFF, colour).
add_executable(mugshot
  main.cc
  command.cc
  input_flags.cc
  json_output.cc
  add_view.cc
  bulk_upload.cc
  classify.cc
  list.cc
  delete.cc
  delete_view.cc
  info.cc
  health.cc
  input.cc
  crop_input.cc
  image_io.cc
  synth.cc
  eval_command.cc
  eval.cc
  eval_checks.cc
  eval_baselines.cc
  report.cc
  baselines.cc
  seg_eval.cc
  seg_score.cc
  seg_baselines.cc
)
target_link_libraries(mugshot PRIVATE
  mugshot::client_pcl
  mugshot::sim
  pcl_io
  pcl_features
  pcl_search
  pcl_segmentation
  pcl_filters
  pcl_sample_consensus
  pcl_kdtree
  pcl_octree
  CLI11::CLI11
  nlohmann_json::nlohmann_json
  PkgConfig::PNG
  PkgConfig::TIFF
  PkgConfig::TURBOJPEG)
target_compile_options(mugshot PRIVATE -Wall -Wextra)
