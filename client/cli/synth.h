// `mugshot synth`: writes a synthetic RGB-D dataset with the virtual sensor
// (mugshot::sim). Runs locally; needs no server.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mugshot::cli {

struct SynthFlags {
  std::vector<std::string> objects{"paper"};
  int views = 40;
  uint64_t seed = 1;
  int objects_per_scene = 1;
  bool vary_objects_per_scene = false;
  int scenes = 0;
  int views_per_scene = 1;
  int distractors = 0;
  bool no_wall = false;
  bool no_clutter = false;
  bool uncompressed = false;
  bool overwrite = false;
  // sim::SensorModel::Preset name.
  std::string sensor = "kinect";
  // Camera distance range from the table-top centre; empty = the scene
  // default (0.6-1.4 m).
  std::vector<float> camera_distance_m;
  std::string out;
};

// Exit code: 0 ok, 2 bad flags or unknown objects, 1 I/O failure.
int RunSynth(const SynthFlags& flags);

}  // namespace mugshot::cli
