// Golden files: outputs committed under tests/ that a test compares its own
// output with. MUGSHOT_WRITE_GOLDEN=1 makes the test write its fresh output
// there first: the deliberate update each such test's comment describes.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>

namespace mugshot::testing {

// tests/<relative> in the source tree.
inline std::filesystem::path GoldenPath(const std::string& relative) {
  return std::filesystem::path(MUGSHOT_SOURCE_DIR) / "tests" / relative;
}

// The committed bytes of tests/<relative>; nullopt when the file is missing.
// With MUGSHOT_WRITE_GOLDEN=1, `fresh` is written there first.
inline std::optional<std::string> ReadGolden(const std::string& relative,
                                             const std::string& fresh) {
  const std::filesystem::path path = GoldenPath(relative);
  if (const char* w = std::getenv("MUGSHOT_WRITE_GOLDEN"); w && *w == '1') {
    std::filesystem::create_directories(path.parent_path());
    std::ofstream(path, std::ios::binary) << fresh;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  return std::string(std::istreambuf_iterator<char>(in),
                     std::istreambuf_iterator<char>());
}

}  // namespace mugshot::testing
