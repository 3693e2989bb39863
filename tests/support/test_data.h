// Locating the shared sensor data. Tests that need it call
// MUGSHOT_REQUIRE_DATA("mosd") first: it skips the test with a message when
// the folder is missing, so a fresh machine without ../shared still passes.
#pragma once

#include <gtest/gtest.h>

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

#define MUGSHOT_REQUIRE_DATA(rel)                                         \
  do {                                                                    \
    if (!std::filesystem::exists(::mugshot::testing::DataPath(rel))) {    \
      GTEST_SKIP() << "sensor data not found: "                           \
                   << ::mugshot::testing::DataPath(rel)                   \
                   << " (set MUGSHOT_DATA_DIR or provide ../shared/data)"; \
    }                                                                     \
  } while (0)
