// The flags of the subcommands that send clouds (add-view, bulk-upload,
// classify) and the check of their inputs before any request is made.
#pragma once

#include <string>
#include <vector>

#include "mugshot/client/pcl_adapter.h"
#include "mugshot/client/types.h"
#include "mugshot/core/status.h"

namespace CLI {
class App;
}  // namespace CLI

namespace mugshot::cli::internal {

// Flags shared by every command that reads clouds; the defaults are the
// flags' defaults. CLI11 checks the names against the lists in
// AddInputFlags, so AdapterOptions can rely on them.
struct InputFlags {
  std::string depth_encoding = "rvl";     // --depth-encoding rvl|zstd
  std::string color_encoding = "jpeg";    // --color-encoding jpeg|png|zstd|none
  int jpeg_quality = 90;                  // --jpeg-quality, 1-100
  float quantum_m = 0.001f;               // --quantum, metres
  float depth_unit_m = 0.001f;            // --depth-unit, metres per count
  std::string kind = "auto";              // --kind auto|scene|cluster
  std::vector<std::string> depth_images;  // --depth-image, repeatable
  std::vector<std::string> color_images;  // --color-image, one per depth
  std::string intrinsics;                 // --intrinsics "fx,fy,cx,cy"
};

// Adds the flags to `app`; --depth-image, --color-image and --intrinsics
// only with image_pairs. The options write into *f, which must outlive
// the parse.
void AddInputFlags(CLI::App* app, InputFlags* f, bool image_pairs);

// The adapter's options from parsed flags.
client::PclAdapterOptions AdapterOptions(const InputFlags& f);

// One input: a cloud file, or a depth (+ colour) image pair.
struct InputSpec {
  std::string name;  // what we print: the file, or the depth image
  std::string color;
  bool is_pair = false;
};

// Checks the inputs exist, are readable and have a known type before any
// request is made, so a typo costs no partial upload. Prints the problem and
// returns false.
bool CollectInputs(const std::vector<std::string>& files, const InputFlags& f,
                   std::vector<InputSpec>* out, wire::Intrinsics* intrinsics);

// Reads one input (k: the intrinsics of an image pair); a cloud file's
// error names the file.
StatusOr<client::CloudInput> LoadInput(const InputSpec& in,
                                       const client::PclAdapterOptions& options,
                                       const wire::Intrinsics& k);

}  // namespace mugshot::cli::internal
