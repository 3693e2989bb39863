// Reading the CLI's inputs into client::CloudInput: .pcd/.ply point clouds
// (organized -> RGB-D frame, unorganized -> packed cluster) and RGB-D image
// pairs. Errors are kInvalidArgument with a reason, without the path (but
// see LoadCloudFile).
#pragma once

#include <optional>
#include <string>

#include "mugshot/client/pcl_adapter.h"
#include "mugshot/client/types.h"
#include "mugshot/core/status.h"

namespace mugshot::cli {

// True for names the loader accepts (.pcd, .ply, <view>_crop.png; any case).
bool IsCloudFile(const std::string& path);

// Loads x y z and, when present, rgb/rgba. Extra fields are ignored. A file
// that parses but has no x y z fields (a descriptor file, such as PCL's
// *_vfh.pcd) is kFailedPrecondition: it is not a cloud of points. A
// <view>_crop.png is an object crop (crop_input.h) with the Washington RGB-D
// dataset's intrinsics: a cluster, or with options.kind kScene the crop.
StatusOr<client::CloudInput> LoadCloudFile(
    const std::string& path, const client::PclAdapterOptions& options);

// depth: 16-bit PNG/TIFF of counts of options.depth_unit_m. color may be
// empty (grey points). The frame is a scene unless options.kind says else.
StatusOr<client::CloudInput> LoadRgbdPair(
    const std::string& depth_path, const std::string& color_path,
    const wire::Intrinsics& intrinsics,
    const client::PclAdapterOptions& options);

// "fx,fy,cx,cy" with positive focal lengths.
std::optional<wire::Intrinsics> ParseIntrinsics(const std::string& s);

}  // namespace mugshot::cli
