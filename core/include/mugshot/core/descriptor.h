// Plain descriptor types shared by core, db and the service, and the one
// check of their shape (ValidateDescriptor). No PCL here, so db and the
// server's storage code do not pull PCL headers.
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot {

// Bins of PCL's VFH signature: 45 x 3 angle bins + 45 distance bins + 128
// viewpoint bins.
inline constexpr int kVfhBins = 308;

// Object geometry measured in the supporting-plane frame, metres.
// height_m: largest distance of a cluster point above the plane.
// major_m >= minor_m: sides of the minimum-area rectangle enclosing the
// points projected onto the plane. Sorting makes them yaw-invariant.
// plane_known is false when no plane was given or found; the extents are
// then measured with "up" taken as the camera's -y axis (see descriptors.h).
struct Geometry {
  float height_m = 0.0f;
  float major_m = 0.0f;
  float minor_m = 0.0f;
  bool plane_known = false;
};

// Everything the classifier needs about one view of one object.
// vfh:   kVfhBins values, each >= eps, summing to 1.
// color: 3 * bins values: the R (or first channel) block, then G, then B;
//        each block sums to 1. Empty when the cloud had no colour.
// range_m: distance from the sensor to the cluster centroid, used to scale
//        geometry tolerances with the sensor's depth noise.
struct ViewDescriptor {
  std::vector<float> vfh;
  Geometry geometry;
  std::vector<float> color;
  float range_m = 0.0f;
  int32_t num_points = 0;
};

// The rules every descriptor obeys wherever it enters (the store's AddView,
// AddViews, UpdateDescriptor and ApplyChange; the classifier's Add and
// Classify), so that what one accepts the other accepts too:
//   vfh:   exactly kVfhBins bins, each finite and >= 0;
//   color: a multiple of 3 values (0 allowed), each finite and >= 0;
//   geometry: height_m, major_m and minor_m finite;
//   range_m: finite and >= 0;
//   num_points: >= 0.
// NaN and +-Inf fail wherever a finite value is wanted. Sums (a histogram
// summing to 1) are not checked: they hold only up to rounding.
// Returns kInvalidArgument naming the first rule broken, with the offending
// index and value, prefixed by `what` and ": " when `what` is not empty
// ("query: vfh bin 3 is -0.5, want a finite value >= 0"). Pure, thread-safe.
Status ValidateDescriptor(const ViewDescriptor& d, std::string_view what = {});

}  // namespace mugshot
