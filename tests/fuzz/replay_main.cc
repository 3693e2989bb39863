// Replays saved inputs through a fuzzer's entry point without libFuzzer, so
// the normal (gcc) build runs tests/fuzz/regressions/<fuzzer>/ and the
// committed seeds as an ordinary CTest test. An input that still breaks the
// code aborts (FUZZ_CHECK) or crashes, and the test fails.
//
// Usage: <replay> PATH...   (files, or folders whose files are all replayed,
// except README.md). A path that does not exist, or no input at all, fails
// the run: a mistyped folder must not pass as "nothing to replay". An input
// whose file name ends in "_ok" must be accepted (fuzz::MustAccept).
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <system_error>
#include <vector>

#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  std::vector<fs::path> files;
  for (int i = 1; i < argc; ++i) {
    const fs::path p(argv[i]);
    std::error_code ec;
    if (fs::is_directory(p, ec)) {
      for (const auto& e : fs::directory_iterator(p, ec)) {
        if (e.is_regular_file() && e.path().filename().string()[0] != '.' &&
            e.path().filename() != "README.md") {
          files.push_back(e.path());
        }
      }
    } else if (fs::is_regular_file(p, ec)) {
      files.push_back(p);
    } else {
      std::fprintf(stderr, "replay: %s is %s\n", argv[i],
                   fs::exists(p, ec) ? "neither a file nor a folder"
                                     : "missing");
      return 2;
    }
  }
  if (files.empty()) {
    std::fprintf(stderr, "replay: no input in any of the %d paths\n",
                 argc - 1);
    return 2;
  }
  std::sort(files.begin(), files.end());  // stable order in the log
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    if (!in) {
      std::fprintf(stderr, "replay: cannot read %s\n", f.c_str());
      return 2;
    }
    const std::vector<char> bytes((std::istreambuf_iterator<char>(in)),
                                  std::istreambuf_iterator<char>());
    const std::string name = f.filename().string();
    mugshot::fuzz::MustAccept() =
        name.size() >= 3 && name.compare(name.size() - 3, 3, "_ok") == 0;
    std::printf("replay: %s (%zu bytes%s)\n", f.c_str(), bytes.size(),
                mugshot::fuzz::MustAccept() ? ", must be accepted" : "");
    std::fflush(stdout);  // name the culprit before a crash
    LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()),
                           bytes.size());
  }
  std::printf("[figure] fuzz replay: %zu inputs ok\n", files.size());
  return 0;
}
