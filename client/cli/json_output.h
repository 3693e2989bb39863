// The --json output helpers that more than one subcommand uses (classify,
// list).
#pragma once

#include <nlohmann/json.hpp>

#include "mugshot/client/types.h"

namespace mugshot::cli::internal {

// Shortest decimal that round-trips the float, so JSON shows 0.9, not
// 0.89999997615814209. NaN and infinities become 0 (JSON has neither).
double J(float v);

// {"height_m", "major_m", "minor_m", "plane_known"}, metres.
nlohmann::json GeometryJson(const client::Geometry& g);

}  // namespace mugshot::cli::internal
