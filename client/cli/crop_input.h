// Reading an object crop: the form in which the Washington RGB-D Object
// Dataset (and much robot software) holds one segmented object of a frame.
// A view <stem> is four files side by side:
//   <stem>_crop.png       RGB8 colour crop
//   <stem>_depthcrop.png  16-bit depth crop, counts of 1 mm (0 = no return)
//   <stem>_maskcrop.png   8-bit mask of the object (non-zero = object)
//   <stem>_loc.txt        "x0,y0": the crop's top-left pixel in the full frame
// Crop pixel (column j, row i) at depth d is the point z = d * unit,
// x = (j + x0 - cx) z / fx, y = (i + y0 - cy) z / fy, with the full frame's
// intrinsics (the dataset's own: fx = fy = 570.3, cx = 320, cy = 240).
// CLI-only, like image_io.h.
#pragma once

#include <string>

#include "mugshot/client/pcl_adapter.h"
#include "mugshot/client/types.h"
#include "mugshot/core/status.h"
#include "mugshot/wire/codec.h"

namespace mugshot::cli {

// The Washington RGB-D Object Dataset's Kinect intrinsics (its depthToCloud).
inline constexpr wire::Intrinsics kCropDatasetIntrinsics{570.3f, 570.3f, 320.0f,
                                                         240.0f};

// True for a path whose name ends in "_crop.png" (any case): the colour file
// that names a crop view.
bool IsCropFile(const std::string& path);

// Loads the crop view whose colour file is `crop_path`.
//   kind kCluster or kAuto: the masked pixels with depth, as a packed cluster
//     (kind kCluster): the object as its mask segments it. The pixels
//     outside the mask give the plane it stands on, sent with the cluster
//     (ClusterInput::plane) so that its height is measured above it: RANSAC
//     on up to 20000 of them, the first of up to 3 planes that holds a fifth
//     of them, has the object above it and its lowest points within 5 cm
//     (a wall behind the object has it in front, not on top). No such plane
//     (a crop of the object alone): no plane is sent.
//   kind kScene: the whole crop as a small RGB-D frame (kind kScene), so the
//     server segments the object from the surface around it itself.
// depth_unit_m, encodings and quantum_m come from `options`.
// kInvalidArgument (reason without the path of crop_path; sibling files are
// named): a missing or unreadable sibling, sizes that differ, a bad loc
// line, or a mask without any pixel that has depth (cluster kind).
StatusOr<client::CloudInput> LoadCropView(
    const std::string& crop_path, const wire::Intrinsics& intrinsics,
    const client::PclAdapterOptions& options);

}  // namespace mugshot::cli
