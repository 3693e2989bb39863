// The model of a Kinect-class structured-light RGB-D camera: intrinsics and
// every imperfection the renderer adds. Plain value types.
#pragma once

#include <Eigen/Core>

#include <string>
#include <string_view>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot::sim {

// Pinhole intrinsics of the depth/colour camera (registered, so one model).
// Pixel (u, v) looks along ((u - cx) / fx, (v - cy) / fy, 1): pixel centres
// sit on integer coordinates, the defaults put the optical axis at the image
// centre of a 640x480 frame.
struct Intrinsics {
  int width = 640;
  int height = 480;
  float fx = 525.0f;
  float fy = 525.0f;
  float cx = 319.5f;
  float cy = 239.5f;
};

// Every sensor effect, each configurable; setting the magnitude to zero (or
// the flag to false) switches it off. Lengths in metres, angles in degrees,
// colours as fractions of full scale. The defaults imitate a Kinect v1 at
// 0.5-2 m (Khoshelham & Elberink 2012; Nguyen et al. 2012).
struct SensorModel {
  Intrinsics intrinsics;

  // Returns outside [min_range_m, max_range_m] (measured along z) are missing.
  float min_range_m = 0.4f;
  float max_range_m = 4.5f;

  // Axial (depth) noise: Gaussian with
  //   sigma(z) = axial_noise_base_m + axial_noise_quadratic_m *
  //              (z - axial_noise_reference_m)^2      (z in metres)
  // i.e. 1.2 mm + 1.9 mm * (z - 0.4 m)^2 by default.
  float axial_noise_base_m = 0.0012f;
  float axial_noise_quadratic_m = 0.0019f;
  float axial_noise_reference_m = 0.4f;

  // Disparity quantisation: depth z maps to disparity f * b / z pixels, which
  // is rounded to multiples of disparity_step_px, so the depth step is about
  // z^2 * step / (f * b) (2 mm at 0.8 m, 6 mm at 1.4 m). 0 disables.
  float disparity_step_px = 0.125f;
  float baseline_m = 0.075f;

  // Lateral noise: each pixel reads depth from a neighbour displaced by a
  // Gaussian of this many pixels (rounded), which smears depth edges.
  float lateral_jitter_px = 0.5f;

  // No return where the angle between the viewing ray and the surface normal
  // exceeds this (the projected pattern is too stretched to correlate).
  // >= 90 disables.
  float max_incidence_deg = 78.0f;

  // No return within depth_edge_band_px pixels (Chebyshev distance) of a
  // depth discontinuity larger than depth_edge_jump_m + depth_edge_jump_rel *
  // z, on both sides of the edge. band 0 disables.
  int depth_edge_band_px = 1;
  float depth_edge_jump_m = 0.02f;
  float depth_edge_jump_rel = 0.02f;

  // Independent per-pixel probability of a missing return.
  float dropout_probability = 0.005f;

  // Per-channel Gaussian colour noise, as a fraction of full scale.
  float color_noise_sigma = 0.015f;

  // Shading: colour = albedo * (ambient + diffuse * max(0, n . l)) * gain *
  // white_balance[channel], with l the direction towards the light.
  // When randomize_lighting is set, each rendered view draws its light
  // direction (elevation in [light_elevation_min_deg, max], any azimuth),
  // ambient level, gain in [gain_min, gain_max] and per-channel white balance
  // exp(N(0, white_balance_sigma)); otherwise the fixed values below are used.
  bool randomize_lighting = true;
  float ambient = 0.35f;
  float diffuse = 0.65f;
  float ambient_min = 0.25f;
  float ambient_max = 0.45f;
  float light_elevation_min_deg = 35.0f;
  float light_elevation_max_deg = 85.0f;
  float gain_min = 0.8f;
  float gain_max = 1.2f;
  float white_balance_sigma = 0.06f;

  // A noise-free, effect-free sensor: exact depth, no dropout, fixed lighting
  // from above. For tests and for rendering ground truth.
  static SensorModel Ideal();

  // Named sensor models, for training on one camera and testing on another
  // (`mugshot synth --sensor NAME`, docs/EVALUATION.md "Sensor shift"):
  //   kinect  the defaults above (Kinect v1, VGA);
  //   ideal   Ideal();
  //   noisy   a worn Kinect in bad light: 2.5x axial noise, 1 px lateral
  //           jitter, 3 % dropout, 2 px edge band, 70 deg incidence limit,
  //           3x colour noise, white balance sigma 0.15, gain 0.6-1.4;
  //   qvga    Kinect v1 in its 320x240 mode (fx = fy = 262.5): a quarter of
  //           the points per object;
  //   d435    an active-stereo camera in the RealSense D435 class: 848x480,
  //           fx = fy = 430 (wider field of view), 5 cm baseline, noise
  //           growing as 1 mm + 4.5 mm * z^2, finer disparity steps (1/16 px),
  //           less dropout, brighter ambient light, white balance sigma 0.1.
  // The figures of noisy and d435 are plausible values, not a calibration
  // of a particular unit. Unknown name: kInvalidArgument listing the names.
  static StatusOr<SensorModel> Preset(std::string_view name);
  static std::vector<std::string> PresetNames();

  // Standard deviation of the axial noise at depth z (metres).
  float AxialSigma(float z) const;
  // Spacing of quantised depths near z (0 when quantisation is off).
  float DepthStep(float z) const;
};

// The light of one view. direction_world points from the scene towards the
// light (unit vector, world frame: z up).
struct Lighting {
  Eigen::Vector3f direction_world = Eigen::Vector3f(0.3f, 0.2f, 0.93f);
  float ambient = 0.35f;
  float diffuse = 0.65f;
  float gain = 1.0f;
  Eigen::Vector3f white_balance = Eigen::Vector3f::Ones();
};

}  // namespace mugshot::sim
