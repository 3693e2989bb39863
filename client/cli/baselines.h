// The plain recognisers `mugshot eval` runs beside the server on the same
// split, so that a report shows what each of mugshot's stages adds over
// what a user would try first: PCL's VFH (pcl::VFHEstimation on
// pcl::NormalEstimation normals) and a colour histogram, each with chi2
// and one nearest neighbour. CLI-only: it uses PCL's features directly.
#pragma once

#include <string>
#include <vector>

#include "mugshot/client/types.h"

namespace mugshot::cli {

// Normal radius of the PCL VFH baseline: PCL's VFH tutorial's 3 cm.
inline constexpr float kBaselineNormalRadiusM = 0.03f;
// Bins per channel of the colour baseline (three blocks, each summing to 1).
inline constexpr int kBaselineColorBins = 16;

// Descriptors of one view for the baselines; a vector is empty when that
// baseline cannot describe the view: an RGB-D frame (the baselines take a
// segmented object, not a scene), fewer than 3 points with a normal, no
// colour (every point black).
struct BaselineFeatures {
  std::vector<float> pcl_vfh;  // 308 bins, as pcl::VFHEstimation returns
  std::vector<float> color;    // 3 x kBaselineColorBins, RGB
};
BaselineFeatures ComputeBaselineFeatures(const client::CloudInput& input);

// sum (a - b)^2 / (a + b) over the bins where a + b > 0 (FLANN's
// ChiSquareDistance, the PCL tutorial's). Sizes must agree.
double ChiSquare(const std::vector<float>& a, const std::vector<float>& b);

}  // namespace mugshot::cli
