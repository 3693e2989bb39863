// `mugshot synth`: writes a synthetic RGB-D dataset with the virtual sensor
// (mugshot::sim). Runs locally; needs no server.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mugshot::cli {

// The flags of `mugshot synth`, as CLI11 parses them (MakeSynthCommand in
// synth.cc registers them); the defaults are the flags' defaults.
struct SynthFlags {
  // "paper", object names or .ply/.obj mesh paths.
  std::vector<std::string> objects{"paper"};
  int views = 40;                       // views per object (or scenes)
  uint64_t seed = 1;                    // same seed, same files
  int objects_per_scene = 1;            // 1 = single-object views, up to 4
  bool vary_objects_per_scene = false;  // draw 1..objects_per_scene
  int scenes = 0;                       // multi-object scenes; 0 = views
  int views_per_scene = 1;              // viewpoints per multi-object scene
  int distractors = 0;                  // objects not in the database, 0-3
  bool no_wall = false;                 // no wall behind the table
  bool no_clutter = false;              // no clutter on the floor
  bool uncompressed = false;            // binary PCDs instead of LZF
  bool overwrite = false;               // replace a dataset already in out
  // sim::SensorModel::Preset name.
  std::string sensor = "kinect";
  // Camera distance range from the table-top centre; empty = the scene
  // default (0.6-1.4 m).
  std::vector<float> camera_distance_m;
  std::string out;  // the output folder
};

// Exit code: 0 ok, 2 bad flags or unknown objects, 1 I/O failure.
int RunSynth(const SynthFlags& flags);

}  // namespace mugshot::cli
