#include "synth.h"

#include <iostream>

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

}  // namespace mugshot::cli
