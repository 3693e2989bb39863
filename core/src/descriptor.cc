// ValidateDescriptor: the shape rules of a ViewDescriptor (descriptor.h),
// shared by the model store and the classifier so that neither accepts what
// the other refuses.
#include "mugshot/core/descriptor.h"

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot {
namespace {

// %g: short for ordinary values, and spells out nan and inf.
std::string FormatValue(float x) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", static_cast<double>(x));
  return buf;
}

// Index of the first value that is not finite or is negative; size() when
// there is none.
std::size_t FirstBadBin(const std::vector<float>& v) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i]) || v[i] < 0.0f) return i;
  }
  return v.size();
}

// The rule that `d` breaks first, without the caller's prefix; empty when
// it breaks none.
std::string FirstProblem(const ViewDescriptor& d) {
  if (d.vfh.size() != static_cast<std::size_t>(kVfhBins)) {
    return "vfh has " + std::to_string(d.vfh.size()) + " bins, want " +
           std::to_string(kVfhBins);
  }
  if (const std::size_t i = FirstBadBin(d.vfh); i < d.vfh.size()) {
    return "vfh bin " + std::to_string(i) + " is " + FormatValue(d.vfh[i]) +
           ", want a finite value >= 0";
  }
  if (d.color.size() % 3 != 0) {
    return "colour has " + std::to_string(d.color.size()) +
           " values, want a multiple of 3";
  }
  if (const std::size_t i = FirstBadBin(d.color); i < d.color.size()) {
    return "colour bin " + std::to_string(i) + " is " +
           FormatValue(d.color[i]) + ", want a finite value >= 0";
  }
  const Geometry& g = d.geometry;
  const std::pair<const char*, float> extents[] = {
      {"height_m", g.height_m}, {"major_m", g.major_m}, {"minor_m", g.minor_m}};
  for (const auto& [name, value] : extents) {
    if (!std::isfinite(value)) {
      return std::string("geometry ") + name + " is " + FormatValue(value) +
             ", want a finite value";
    }
  }
  if (!std::isfinite(d.range_m) || d.range_m < 0.0f) {
    return "range_m is " + FormatValue(d.range_m) +
           ", want a finite value >= 0";
  }
  if (d.num_points < 0) {
    return "num_points is " + std::to_string(d.num_points) + ", want >= 0";
  }
  return {};
}

}  // namespace

Status ValidateDescriptor(const ViewDescriptor& d, std::string_view what) {
  std::string problem = FirstProblem(d);
  if (problem.empty()) return OkStatus();
  if (!what.empty()) problem = std::string(what) + ": " + problem;
  return InvalidArgumentError(std::move(problem));
}

}  // namespace mugshot
