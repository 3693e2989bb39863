// Locating the shared sensor data. Tests that need it call
// MUGSHOT_REQUIRE_DATA("mosd") first: it skips the test with a message when
// the folder is missing, so a fresh machine without ../shared still passes
// (unless MUGSHOT_DATA_REQUIRED is set, below).
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace mugshot::testing {

inline std::filesystem::path DataDir() {
  if (const char* env = std::getenv("MUGSHOT_DATA_DIR")) return env;
  return MUGSHOT_DATA_DIR;
}

inline std::filesystem::path DataPath(const std::string& rel) {
  return DataDir() / rel;
}

inline std::filesystem::path BinaryDir() { return MUGSHOT_BINARY_DIR; }

}  // namespace mugshot::testing

// With MUGSHOT_DATA_REQUIRED set (CI sets it: .ci/run), missing data fails
// the test instead: a run with every real-data guard skipped must not pass.
namespace mugshot::testing {
inline bool DataRequired() {
  const char* env = std::getenv("MUGSHOT_DATA_REQUIRED");
  return env != nullptr && *env != '\0' && std::string(env) != "0";
}
}  // namespace mugshot::testing
#define MUGSHOT_REQUIRE_DATA(rel)                                           \
  do {                                                                      \
    if (!std::filesystem::exists(::mugshot::testing::DataPath(rel))) {      \
      if (::mugshot::testing::DataRequired()) {                             \
        FAIL() << "sensor data not found: "                                 \
               << ::mugshot::testing::DataPath(rel)                         \
               << " (MUGSHOT_DATA_REQUIRED is set)";                        \
      }                                                                     \
      GTEST_SKIP() << "sensor data not found: "                             \
                   << ::mugshot::testing::DataPath(rel)                     \
                   << " (set MUGSHOT_DATA_DIR or provide ../shared/data)";  \
    }                                                                       \
  } while (0)
