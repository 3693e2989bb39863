// Synthetic training/test datasets: one PCD per frame plus a JSON manifest
// with the ground truth. This is what `mugshot synth` calls.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "mugshot/core/status.h"
#include "mugshot/sim/scene.h"
#include "mugshot/sim/sensor.h"

namespace mugshot::sim {

// objects: names from PaperObjects() / DistractorObjects(), the alias
// "paper" (all seven paper objects), or paths of .ply/.obj meshes (labelled
// by file stem; they must follow the object convention of mesh.h, in
// metres).
//
// objects_per_scene == 1: single-object views; every object gets
// views_per_object frames, each a fresh table, layout, camera and light.
// objects_per_scene > 1 (up to 4): `scenes` multi-object scenes (0 means
// views_per_object), each with objects_per_scene distinct objects drawn from
// the list (or 1..objects_per_scene when vary_objects_per_scene), rendered
// from views_per_scene viewpoints (new camera and light per view).
// distractors: that many distractor objects (box, bottle, bowl, drawn at
// random) join every scene; they are labelled "distractor:<name>".
struct DatasetSpec {
  std::vector<std::string> objects;
  int views_per_object = 40;
  int objects_per_scene = 1;
  bool vary_objects_per_scene = false;
  int scenes = 0;
  int views_per_scene = 1;
  int distractors = 0;
  uint64_t seed = 1;
  SensorModel sensor;
  SceneOptions scene;  // wall / clutter switches live here
  // PCD encoding: binary (default) or binary_compressed (LZF; ~4x smaller,
  // still read by pcl::io::loadPCDFile).
  bool compress_pcd = false;
  // Refuse (kAlreadyExists) to write into a folder that holds a manifest.
  bool overwrite = false;
};

// Writes `out`/frame_NNNNNN.pcd (organized 640x480 XYZRGB, NaN where no
// return) and `out`/manifest.json:
//   { "format": "mugshot-sim/1", "seed", "intrinsics", "sensor", "objects":
//     [{name, height_m, footprint_radius_m, vertices, faces}], "frames": [
//     { "file", "scene", "view", "seed",
//       "camera": {distance_m, elevation_deg, azimuth_deg,
//                  world_from_camera (4x4 row-major)},
//       "table": {size_m [l, w, h], plane [a, b, c, d] (camera frame, d > 0)},
//       "lighting": {direction_world, ambient, diffuse, gain, white_balance},
//       "objects": [{label, distractor, instance_id, position_m [x, y] (table
//                    frame), yaw_rad, scale, height_m, camera_from_object
//                    (4x4 row-major), pixel_count, pixels_rle [start, length,
//                    start, length, ...] over indices v * 640 + u}] } ] }
// Object pixels are those with a finite point produced by that object.
// Frame k is a pure function of (spec, k): the same spec gives byte-identical
// files. Creates `out` if needed.
// Errors: kInvalidArgument (bad spec, unknown object, unreadable mesh),
// kAlreadyExists (manifest present and !overwrite), kInternal (I/O).
// Not thread-safe with respect to `out`.
Status WriteDataset(const DatasetSpec& spec, const std::filesystem::path& out);

// The object list a spec resolves to (after expanding "paper" and loading
// files), in order, each labelled. Used by WriteDataset; handy for tools.
StatusOr<std::vector<ObjectRequest>> ResolveObjects(
    const std::vector<std::string>& objects);

// Run-length encoding of a sorted list of pixel indices as (start, length)
// pairs, and back.
std::vector<int32_t> EncodeRle(const std::vector<int32_t>& sorted_indices);
std::vector<int32_t> DecodeRle(const std::vector<int32_t>& rle);

}  // namespace mugshot::sim
