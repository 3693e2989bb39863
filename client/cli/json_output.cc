// The shared --json output helpers (json_output.h).
#include "json_output.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace mugshot::cli::internal {

namespace mc = mugshot::client;
using json = nlohmann::json;

double J(float v) {
  if (!std::isfinite(v)) return 0.0;
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.7g", static_cast<double>(v));
  return std::strtod(buf, nullptr);
}

json GeometryJson(const mc::Geometry& g) {
  return {{"height_m", J(g.height_m)},
          {"major_m", J(g.major_m)},
          {"minor_m", J(g.minor_m)},
          {"plane_known", g.plane_known}};
}

}  // namespace mugshot::cli::internal
