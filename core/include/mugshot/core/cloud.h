// The point type mugshot works on: XYZ in metres in the camera frame
// (x right, y down, z forward, sensor at the origin) plus packed RGB.
// Organized clouds (width x height, e.g. 640x480) mark missing returns with
// NaN coordinates; unorganized clouds have height 1.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

namespace mugshot {

using Point = pcl::PointXYZRGB;
using Cloud = pcl::PointCloud<Point>;

}  // namespace mugshot
