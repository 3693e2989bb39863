// `mugshot synth`: the synthetic dataset writer (synth.h) and its flags.
#include "synth.h"

#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "command.h"
#include "mugshot/sim/dataset.h"

namespace mugshot::cli {

int RunSynth(const SynthFlags& f) {
  sim::DatasetSpec spec;
  spec.objects = f.objects;
  spec.views_per_object = f.views;
  spec.seed = f.seed;
  spec.objects_per_scene = f.objects_per_scene;
  spec.vary_objects_per_scene = f.vary_objects_per_scene;
  spec.scenes = f.scenes;
  spec.views_per_scene = f.views_per_scene;
  spec.distractors = f.distractors;
  spec.scene.wall = !f.no_wall;
  spec.scene.clutter = !f.no_clutter;
  // A raw VGA XYZRGB PCD is ~4.9 MB; LZF keeps a 40-view paper set in the
  // hundreds of MB instead of 1.4 GB, and PCL still reads it.
  spec.compress_pcd = !f.uncompressed;
  spec.overwrite = f.overwrite;
  StatusOr<sim::SensorModel> sensor = sim::SensorModel::Preset(f.sensor);
  if (!sensor.ok()) {
    std::cerr << "mugshot: synth: --sensor: " << sensor.status().message()
              << "\n";
    return 2;
  }
  spec.sensor = *sensor;
  if (!f.camera_distance_m.empty()) {
    if (f.camera_distance_m.size() != 2 ||
        !(f.camera_distance_m[0] > 0.0f) ||
        !(f.camera_distance_m[1] >= f.camera_distance_m[0])) {
      std::cerr << "mugshot: synth: --camera-distance wants MIN,MAX in metres "
                   "with 0 < MIN <= MAX\n";
      return 2;
    }
    spec.scene.camera_distance_min_m = f.camera_distance_m[0];
    spec.scene.camera_distance_max_m = f.camera_distance_m[1];
  }
  const Status st = sim::WriteDataset(spec, f.out);
  if (!st.ok()) {
    std::cerr << "mugshot: synth: " << f.out << ": " << st.message() << "\n";
    return st.code() == StatusCode::kInternal ? 1 : 2;
  }
  std::cerr << "synth: wrote " << f.out << "/manifest.json\n";
  return 0;
}

Command MakeSynthCommand(CLI::App* parent) {
  auto f = std::make_shared<SynthFlags>();
  CLI::App* synth = parent->add_subcommand(
      "synth", "Write a synthetic RGB-D dataset with the virtual sensor");
  synth->add_option("--objects", f->objects,
                    "'paper' (the seven paper objects), object names "
                    "(mug_tiny, ..., box, bottle, bowl) or .ply/.obj meshes")
      ->delimiter(',')
      ->capture_default_str();
  synth->add_option("--views", f->views, "Views per object (or scenes)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  synth->add_option("--seed", f->seed, "Seed; same seed, same files")
      ->capture_default_str();
  synth->add_option("--objects-per-scene", f->objects_per_scene,
                    "1 = single-object views; 2-4 = multi-object scenes")
      ->check(CLI::Range(1, 4))
      ->capture_default_str();
  synth->add_flag("--vary-objects-per-scene", f->vary_objects_per_scene,
                  "Draw 1..objects-per-scene objects per scene");
  synth->add_option("--scenes", f->scenes,
                    "Multi-object scenes to write (0 = --views)");
  synth->add_option("--views-per-scene", f->views_per_scene,
                    "Viewpoints per multi-object scene")
      ->check(CLI::Range(1, 1000));
  synth->add_option("--distractors", f->distractors,
                    "Distractor objects (not in the database) per scene")
      ->check(CLI::Range(0, 3));
  synth->add_flag("--no-wall", f->no_wall, "No wall behind the table");
  synth->add_flag("--no-clutter", f->no_clutter, "No clutter on the floor");
  synth->add_flag("--uncompressed", f->uncompressed,
                  "Write binary PCDs (~4.9 MB/frame) instead of LZF");
  synth->add_option("--sensor", f->sensor,
                    "Sensor model: kinect (Kinect v1 VGA), ideal, noisy, qvga "
                    "(320x240), d435 (848x480 active stereo)")
      ->capture_default_str();
  synth->add_option("--camera-distance", f->camera_distance_m,
                    "MIN,MAX camera distance from the table centre in metres "
                    "(default 0.6,1.4)")
      ->delimiter(',')
      ->expected(2);
  synth->add_flag("--overwrite", f->overwrite,
                  "Replace an existing dataset in OUT");
  synth->add_option("OUT", f->out, "Output folder")->required();
  return {synth, [f](const Globals&) { return RunSynth(*f); }};
}

}  // namespace mugshot::cli
