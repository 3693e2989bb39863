// The `mugshot` CLI as a user runs it: a real binary against a real
// mugshotd, checking stdout (tables / JSON), stderr and exit codes
// (0 ok, 1 server error, 2 usage error).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "server_process.h"
#include "synthetic_views.h"
#include "test_data.h"

namespace mugshot::testing {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

fs::path CliPath() {
  return fs::path(MUGSHOT_BINARY_DIR) / "client" / "cli" / "mugshot";
}

std::vector<std::string> Lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string line; std::getline(in, line);) {
    if (!line.empty()) out.push_back(line);
  }
  return out;
}

bool Contains(const std::string& hay, const std::string& needle) {
  return hay.find(needle) != std::string::npos;
}

std::vector<fs::path> KitchenViews(const std::string& object) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(DataPath("vfh-kitchen") / object)) {
    const std::string n = e.path().filename().string();
    if (n.size() > 9 && n.substr(n.size() - 9) == "_nxyz.pcd") {
      out.push_back(e.path());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The layouts a .ply of a point cloud comes in: PCL's writer with a camera
// element (ascii or binary, with alpha), and PCL's use_camera = false
// layout, whose obj_info num_cols / num_rows and range_grid place the
// vertices on a grid (here one row, every cell filled).
enum class PlyLayout { kAscii, kBinaryRgba, kRangeGridAscii };

bool WritePly(const std::string& path, const wire::Points& p,
              PlyLayout layout) {
  std::ofstream f(path, std::ios::binary);
  const size_t n = p.size();
  const bool binary = layout == PlyLayout::kBinaryRgba;
  f << "ply\nformat " << (binary ? "binary_little_endian" : "ascii")
    << " 1.0\ncomment written by cli_test\n";
  if (layout == PlyLayout::kRangeGridAscii) {
    f << "obj_info is_mesh 0\nobj_info num_cols " << n
      << "\nobj_info num_rows 1\n";
  }
  f << "element vertex " << n << "\nproperty float x\nproperty float y\n"
    << "property float z\nproperty uchar red\nproperty uchar green\n"
    << "property uchar blue\n";
  if (binary) f << "property uchar alpha\n";
  if (layout == PlyLayout::kRangeGridAscii) {
    f << "element range_grid " << n
      << "\nproperty list uchar int vertex_indices\n";
  }
  f << "end_header\n";
  for (size_t i = 0; i < n; ++i) {
    if (binary) {
      f.write(reinterpret_cast<const char*>(&p.xyz[3 * i]), 12);
      const uint8_t rgba[4] = {p.rgb[3 * i], p.rgb[3 * i + 1], p.rgb[3 * i + 2],
                               255};
      f.write(reinterpret_cast<const char*>(rgba), 4);
    } else {
      f << p.xyz[3 * i] << ' ' << p.xyz[3 * i + 1] << ' ' << p.xyz[3 * i + 2]
        << ' ' << int{p.rgb[3 * i]} << ' ' << int{p.rgb[3 * i + 1]} << ' '
        << int{p.rgb[3 * i + 2]} << '\n';
    }
  }
  if (layout == PlyLayout::kRangeGridAscii) {
    for (size_t i = 0; i < n; ++i) f << "1 " << i << '\n';
  }
  f.close();
  return f.good();
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    ASSERT_TRUE(fs::exists(CliPath())) << CliPath() << " not built";
    ASSERT_TRUE(fs::exists(MugshotdPath())) << MugshotdPath() << " not built";
    ASSERT_TRUE(server_.Start(tmp_.path() / "t.db")) << server_.log();
  }
  void TearDown() override {
    if (server_.running()) EXPECT_EQ(server_.Stop(), 0) << server_.log();
  }

  // mugshot --server <ours> args... with MUGSHOT_SERVER unset.
  ProcessResult Cli(std::vector<std::string> args) {
    std::vector<std::string> argv = {CliPath().string(), "--server",
                                     server_.address()};
    argv.insert(argv.end(), args.begin(), args.end());
    return RunProcess(argv, {{"MUGSHOT_SERVER", std::nullopt}});
  }
  // Without --server: only the environment (or the default) applies.
  ProcessResult CliNoServerFlag(
      std::vector<std::string> args,
      const std::map<std::string, std::optional<std::string>>& env) {
    std::vector<std::string> argv = {CliPath().string()};
    argv.insert(argv.end(), args.begin(), args.end());
    return RunProcess(argv, env);
  }

  std::string WriteView(const std::string& name, Shape shape, uint32_t seed) {
    const fs::path p = tmp_.path() / name;
    EXPECT_TRUE(WriteBinaryPcd(p.string(), SyntheticView(shape, seed)));
    return p.string();
  }

  // list --json as {name: view_count}.
  std::map<std::string, int> ListCounts() {
    ProcessResult r = Cli({"list", "--json"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    std::map<std::string, int> out;
    json j = json::parse(r.out, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << r.out;
    if (j.is_discarded()) return out;
    EXPECT_EQ(Lines(r.out).size(), 1u);
    for (const json& o : j.at("objects")) {
      out[o.at("name").get<std::string>()] = o.at("view_count").get<int>();
      EXPECT_TRUE(o.contains("mean_geometry"));
    }
    return out;
  }

  TempDir tmp_;
  ServerProcess server_;
};

TEST_F(CliTest, AddViewListDelete) {
  const std::string can1 = WriteView("can1.pcd", Shape::kCylinder, 1);
  const std::string can2 = WriteView("can2.pcd", Shape::kCylinder, 2);
  const std::string box1 = WriteView("box1.pcd", Shape::kBox, 3);

  ProcessResult r = Cli({"add-view", "--object", "can", can1, can2});
  ASSERT_EQ(r.exit_code, 0) << r.err << server_.log();
  ASSERT_EQ(Lines(r.out).size(), 2u) << r.out;
  EXPECT_TRUE(Contains(Lines(r.out)[0], "can1.pcd"));
  EXPECT_TRUE(Contains(Lines(r.out)[0], "created"));
  EXPECT_TRUE(Contains(Lines(r.out)[1], "created"));
  r = Cli({"add-view", "--object", "box", box1});
  ASSERT_EQ(r.exit_code, 0) << r.err;

  EXPECT_EQ(ListCounts(), (std::map<std::string, int>{{"box", 1}, {"can", 2}}));
  r = Cli({"list"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "can")) << r.out;
  EXPECT_TRUE(Contains(r.out, "2 objects, 3 views")) << r.out;

  // Same content again: stored once.
  r = Cli({"add-view", "--object", "can", can1});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "already stored")) << r.out;
  EXPECT_EQ(ListCounts(), (std::map<std::string, int>{{"box", 1}, {"can", 2}}));

  r = Cli({"delete", "can"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, "2 views")) << r.out;
  EXPECT_EQ(ListCounts(), (std::map<std::string, int>{{"box", 1}}));
  r = Cli({"delete", "can"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.err, "NOT_FOUND")) << r.err;
}

TEST_F(CliTest, ClassifiesPlyFilesAndRefusesLayoutsPclWouldCrashOn) {
  for (uint32_t seed = 30; seed < 33; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
      const std::string name =
          std::string(ShapeName(s)) + std::to_string(seed) + ".pcd";
      ProcessResult r =
          Cli({"add-view", "--object", ShapeName(s), WriteView(name, s, seed)});
      ASSERT_EQ(r.exit_code, 0) << r.err;
    }
  }
  const std::map<std::string, int> trained = ListCounts();
  struct Probe {
    Shape shape;
    PlyLayout layout;
    std::string file;
  };
  std::vector<Probe> probes = {
      {Shape::kCylinder, PlyLayout::kAscii, "can.ply"},
      {Shape::kBox, PlyLayout::kBinaryRgba, "box.ply"},
      {Shape::kSphere, PlyLayout::kRangeGridAscii, "ball.ply"}};
  std::vector<std::string> args = {"classify", "--json", "--kind", "cluster"};
  for (Probe& p : probes) {
    p.file = (tmp_.path() / p.file).string();
    ASSERT_TRUE(WritePly(p.file, SyntheticView(p.shape, 99), p.layout));
    args.push_back(p.file);
  }
  // The same views as .pcd: a .ply must give the same points.
  const std::string can_pcd = WriteView("can99.pcd", Shape::kCylinder, 99);
  args.push_back(can_pcd);
  ProcessResult r = Cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), probes.size() + 1) << r.out;
  std::vector<int> points;
  for (size_t i = 0; i < lines.size(); ++i) {
    json j = json::parse(lines[i], nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << lines[i];
    ASSERT_EQ(j.at("objects").size(), 1u) << lines[i];
    const json& o = j.at("objects")[0];
    points.push_back(o.at("points").get<int>());
    const Shape truth = i < probes.size() ? probes[i].shape : Shape::kCylinder;
    EXPECT_EQ(o.at("best_label").get<std::string>(), ShapeName(truth))
        << lines[i];
  }
  EXPECT_EQ(points[0], points[3]) << "can.ply and can99.pcd differ";
  EXPECT_GT(points[0], 0);

  // Headers whose layout makes PCL 1.13's PLY reader write past the cloud
  // (it asserts, so the CLI would abort): refused with the reason.
  const auto write = [&](const std::string& name, const std::string& text) {
    const std::string path = (tmp_.path() / name).string();
    std::ofstream(path, std::ios::binary) << text;
    return path;
  };
  const std::string vertex =
      "element vertex 2\nproperty float x\nproperty float y\n"
      "property float z\n";
  const std::string head = "ply\nformat ascii 1.0\n" + vertex;
  const std::string blue_alone =
      write("blue_alone.ply", head +
                                  "property uchar green\nproperty uchar blue\n"
                                  "property uchar w\nend_header\n"
                                  "1 2 3 4 5 6\n1 2 3 4 5 6\n");
  const std::string cols_alone =
      write("cols_alone.ply", "ply\nformat ascii 1.0\nobj_info num_cols 1\n" +
                                  vertex + "end_header\n1 2 3\n4 5 6\n");
  for (const auto& [path, reason] :
       std::vector<std::pair<std::string, std::string>>{
           {blue_alone, "vertex colour must be uchar red, green, blue"},
           {cols_alone, "num_cols and num_rows come together"}}) {
    r = Cli({"add-view", "--object", "cylinder", path});
    EXPECT_EQ(r.exit_code, 2) << path << ": " << r.err;
    EXPECT_TRUE(Contains(r.err, path)) << r.err;
    EXPECT_TRUE(Contains(r.err, reason)) << r.err;
  }
  EXPECT_EQ(ListCounts(), trained);
}

TEST_F(CliTest, ServerFromEnvironment) {
  ProcessResult r =
      CliNoServerFlag({"health"}, {{"MUGSHOT_SERVER", server_.address()}});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "SERVING\n");
  r = CliNoServerFlag({"info", "--json"}, {{"MUGSHOT_SERVER", server_.address()}});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json j = json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_EQ(j.at("object_count").get<int>(), 0);
  EXPECT_EQ(j.at("server").get<std::string>(), server_.address());
}

TEST_F(CliTest, ClassifySyntheticJson) {
  for (uint32_t seed = 30; seed < 33; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
      const std::string name =
          std::string(ShapeName(s)) + std::to_string(seed) + ".pcd";
      ProcessResult r = Cli({"add-view", "--object", ShapeName(s),
                             WriteView(name, s, seed)});
      ASSERT_EQ(r.exit_code, 0) << r.err;
    }
  }
  const std::string probe_can = WriteView("probe_can.pcd", Shape::kCylinder, 99);
  const std::string probe_box = WriteView("probe_box.pcd", Shape::kBox, 99);
  ProcessResult r = Cli({"classify", "--json", "--kind", "cluster", probe_can,
                         probe_box});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), 2u) << r.out;
  const std::map<std::string, std::string> truth = {{probe_can, "can"},
                                                    {probe_box, "box"}};
  for (size_t i = 0; i < lines.size(); ++i) {
    json j = json::parse(lines[i], nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << lines[i];
    EXPECT_EQ(j.at("file").get<std::string>(), i == 0 ? probe_can : probe_box);
    ASSERT_EQ(j.at("objects").size(), 1u) << lines[i];
    const json& o = j.at("objects")[0];
    EXPECT_EQ(o.at("best_label").get<std::string>(),
              truth.at(j.at("file").get<std::string>()));
    EXPECT_GT(o.at("points").get<int>(), 0);
    EXPECT_TRUE(o.contains("geometry") && o.at("geometry").contains("height_m"));
    EXPECT_EQ(o.at("camera_box").at("min").size(), 3u);
  }
}

TEST_F(CliTest, UsageErrorsExitTwoAndNameTheProblem) {
  ProcessResult r = Cli({});
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;

  r = Cli({"frobnicate"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "frobnicate")) << r.err;

  const std::string missing = (tmp_.path() / "missing.pcd").string();
  r = Cli({"classify", missing});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, missing)) << r.err;
  EXPECT_TRUE(Contains(r.err, "no such file")) << r.err;

  const std::string view = WriteView("v.pcd", Shape::kBox, 1);
  r = Cli({"classify", "--metric", "euclid", view});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "--metric")) << r.err;

  r = Cli({"classify", "--stages", "vfh+magic", view});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "--stages")) << r.err;

  r = Cli({"add-view", view});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "--object")) << r.err;

  const fs::path txt = tmp_.path() / "notes.txt";
  std::ofstream(txt) << "hello\n";
  r = Cli({"classify", txt.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "notes.txt")) << r.err;

  const fs::path garbage = tmp_.path() / "garbage.pcd";
  std::ofstream(garbage) << "this is not a point cloud\n";
  r = Cli({"add-view", "--object", "x", garbage.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "garbage.pcd")) << r.err;

  r = Cli({"classify", "--depth-image", view});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "--intrinsics")) << r.err;

  r = Cli({"classify", "--depth-image", view, "--intrinsics", "525,525,320"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "--intrinsics")) << r.err;

  r = Cli({"bulk-upload", (tmp_.path() / "nodir").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.err, "nodir")) << r.err;

  // Nothing was stored by any of the above.
  EXPECT_TRUE(ListCounts().empty());
}

// The CI guards trust `eval --check`: a missed bar must exit 3, and a bar
// that is not a number must be refused before anything is trained, not read
// as 0 (a bar that always passes).
TEST_F(CliTest, EvalChecksExitThreeOnAMissedBarAndTwoOnAMalformedOne) {
  // box: three views; can: one, so that leaving it out leaves no can and
  // its sample is always wrong: vfh accuracy is at most 3/4.
  const fs::path data = tmp_.path() / "data";
  fs::create_directories(data / "box");
  fs::create_directories(data / "can");
  for (uint32_t seed = 1; seed <= 3; ++seed) {
    ASSERT_TRUE(WriteBinaryPcd((data / "box" / (std::to_string(seed) + ".pcd")).string(),
                               SyntheticView(Shape::kBox, seed)));
  }
  ASSERT_TRUE(WriteBinaryPcd((data / "can" / "1.pcd").string(),
                             SyntheticView(Shape::kCylinder, 1)));
  const std::vector<std::string> eval = {
      "eval", "--leave-one-out", "--test", data.string(), "--stages", "vfh",
      "--metrics", "chi2", "--unknown", "off", "--kind", "cluster"};
  auto with = [&](std::vector<std::string> checks) {
    std::vector<std::string> args = eval;
    for (const std::string& c : checks) {
      args.push_back("--check");
      args.push_back(c);
    }
    return Cli(args);
  };
  ProcessResult r = with({"vfh>=0"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.err, "check vfh>=0: PASS")) << r.err;

  r = with({"vfh>=0", "vfh>=1"});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_TRUE(Contains(r.err, "check vfh>=1: FAIL")) << r.err;
  // A setting the run did not evaluate cannot pass either.
  r = with({"vfh+geometry+color>=0.5"});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_TRUE(Contains(r.err, "setting not evaluated")) << r.err;

  for (const std::string bad :
       {"vfh>=abc", "vfh>=", "vfh>=0.9x", "vfh>=1.5", "vfh>=-0.1",
        "vfh>=nan", "vhf>=0.5", "mean:known>=0.5", "vfh=0.5"}) {
    r = with({bad});
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.err;
    EXPECT_TRUE(Contains(r.err, "bad --check '" + bad + "'")) << r.err;
    EXPECT_FALSE(Contains(r.err, "check " + bad + ":")) << r.err;
  }
  // Segmentation bars go through the same parser.
  r = Cli({"eval", "--segmentation", "--test", data.string(), "--check",
           "coverage>=zero"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_TRUE(Contains(r.err, "bad --check 'coverage>=zero'")) << r.err;
}

// gRPC takes a port modulo 65536: 99999 would listen on, or dial, 34463.
TEST_F(CliTest, PortsOutOfRangeAndZeroTimeoutsAreRefused) {
  ProcessResult r = RunProcess({CliPath().string(), "--server",
                                "127.0.0.1:99999", "list"},
                               {{"MUGSHOT_SERVER", std::nullopt}});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_TRUE(Contains(r.err, "port must be a number in 0..65535")) << r.err;

  r = RunProcess({MugshotdPath(), "--listen", "127.0.0.1:99999", "--db",
                  (tmp_.path() / "p.db").string()},
                 {});
  EXPECT_EQ(r.exit_code, 105) << r.err;  // CLI11's validation failure
  EXPECT_TRUE(Contains(r.err, "port must be a number in 0..65535")) << r.err;
  EXPECT_FALSE(fs::exists(tmp_.path() / "p.db"));

  r = Cli({"--timeout", "0", "list"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_TRUE(Contains(r.err, "in (0, 86400], got 0")) << r.err;
  EXPECT_LT(r.err.size(), 200u) << r.err;
}

TEST_F(CliTest, ServerDownExitsOne) {
  const std::string view = WriteView("v.pcd", Shape::kBox, 1);
  const std::string address = server_.address();
  ASSERT_EQ(server_.Stop(), 0) << server_.log();
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{
           {"list"}, {"health"}, {"classify", view},
           {"add-view", "--object", "box", view}}) {
    std::vector<std::string> argv = {CliPath().string(), "--server", address};
    argv.insert(argv.end(), args.begin(), args.end());
    ProcessResult r = RunProcess(argv, {{"MUGSHOT_SERVER", std::nullopt}});
    EXPECT_EQ(r.exit_code, 1) << args[0] << ": " << r.err;
    EXPECT_TRUE(Contains(r.err, "UNAVAILABLE")) << args[0] << ": " << r.err;
  }
}

// Three kitchen objects (chosen by shape from objects.csv): bulk-upload all
// views but the first of each from a folder of symlinks, re-run (all
// skipped), then classify the held-out views.
TEST_F(CliTest, KitchenBulkUploadRerunAndClassify) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const std::vector<std::string> objects = {"001.324.25", "100.922.16",
                                            "401.431.44"};
  const fs::path dir = tmp_.path() / "kitchen";
  std::map<std::string, int> expected;
  std::vector<std::pair<std::string, std::string>> held_out;  // file, object
  int total = 0;
  for (const std::string& obj : objects) {
    std::vector<fs::path> views = KitchenViews(obj);
    ASSERT_GE(views.size(), 3u);
    held_out.emplace_back(views[0].string(), obj);
    fs::create_directories(dir / obj);
    for (size_t i = 1; i < views.size(); ++i) {
      fs::create_symlink(views[i], dir / obj / views[i].filename());
      // PCL's descriptor file beside each cluster, as the data set keeps
      // it: parsed, holds no points, skipped with a note.
      fs::path vfh = views[i];
      vfh.replace_filename(vfh.stem().string() + "_vfh.pcd");
      ASSERT_TRUE(fs::exists(vfh)) << vfh;
      fs::create_symlink(vfh, dir / obj / vfh.filename());
    }
    expected[obj] = static_cast<int>(views.size()) - 1;
    total += expected[obj];
  }
  std::ofstream(dir / "README.txt") << "not a view\n";  // ignored

  ProcessResult r = Cli({"bulk-upload", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err << server_.log();
  const std::string created = std::to_string(total) + " created, 0 skipped";
  EXPECT_TRUE(Contains(r.out, created)) << r.out;
  EXPECT_TRUE(Contains(r.out, " 0 failed; " + std::to_string(total) +
                                  " files skipped that hold no points"))
      << r.out;
  // stderr is a pipe here: periodic progress lines, not a redrawn bar.
  EXPECT_TRUE(Contains(r.err, std::to_string(2 * total) + "/" +
                                  std::to_string(2 * total) + " views sent"))
      << r.err;
  EXPECT_FALSE(Contains(r.err, "\r")) << r.err;
  EXPECT_EQ(ListCounts(), expected);

  r = Cli({"bulk-upload", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_TRUE(Contains(r.out, "0 created, " + std::to_string(total) +
                                  " skipped"))
      << r.out;
  EXPECT_EQ(ListCounts(), expected);

  std::vector<std::string> args = {"classify", "--json", "--metric", "chi2",
                                   "--stages", "vfh+geometry+color"};
  for (const auto& [file, obj] : held_out) args.push_back(file);
  r = Cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), held_out.size()) << r.out;
  int correct = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    json j = json::parse(lines[i], nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << lines[i];
    EXPECT_EQ(j.at("file").get<std::string>(), held_out[i].first);
    const json& objs = j.at("objects");
    ASSERT_FALSE(objs.empty()) << lines[i];
    for (size_t k = 1; k < objs.size(); ++k) {
      EXPECT_GE(objs[k - 1].at("points").get<int>(),
                objs[k].at("points").get<int>());
    }
    const std::string label = objs[0].at("label").get<std::string>();
    EXPECT_EQ(label, held_out[i].second) << lines[i];
    correct += label == held_out[i].second;
  }
  std::printf("[figure] cli kitchen held-out accuracy: %d/%zu\n", correct,
              held_out.size());

  // The table form names the label too.
  r = Cli({"classify", held_out[0].first});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, held_out[0].second)) << r.out;

  r = Cli({"delete", objects[0]});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expected.erase(objects[0]);
  EXPECT_EQ(ListCounts(), expected);
}

// Ctrl-C during bulk-upload ends the stream after the view being sent:
// the server commits what it received, and the CLI prints the counts so far
// and exits 130; a re-run sends the rest.
TEST_F(CliTest, AnInterruptedBulkUploadCommitsWhatWasSentAndSaysSo) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const fs::path dir = tmp_.path() / "many";
  int total = 0;
  // Every kitchen cluster under ten names: enough views that the first
  // progress line comes long before the last view.
  for (int copy = 0; copy < 10; ++copy) {
    for (const auto& e : fs::directory_iterator(DataPath("vfh-kitchen"))) {
      if (!e.is_directory()) continue;
      const std::string obj = e.path().filename().string() + "_" +
                              std::to_string(copy);
      for (const fs::path& view : KitchenViews(e.path().filename().string())) {
        fs::create_directories(dir / obj);
        fs::create_symlink(view, dir / obj / view.filename());
        ++total;
      }
    }
  }
  ASSERT_GT(total, 500);
  std::vector<std::string> argv = {CliPath().string(), "--server",
                                   server_.address(), "bulk-upload", "--json",
                                   dir.string()};
  ProcessResult r =
      RunProcess(argv, {{"MUGSHOT_SERVER", std::nullopt}},
                 std::chrono::seconds(300),
                 testing::SignalOnStderr{"views sent", SIGINT});
  EXPECT_EQ(r.exit_code, 130) << r.err;
  EXPECT_TRUE(Contains(r.err, "bulk-upload: interrupted")) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_FALSE(lines.empty()) << r.out;
  const json summary = json::parse(lines.back(), nullptr, false);
  ASSERT_FALSE(summary.is_discarded()) << lines.back();
  EXPECT_TRUE(summary.at("interrupted").get<bool>());
  const int created = summary.at("created").get<int>();
  EXPECT_GT(created, 0);
  EXPECT_LT(created, total);
  int stored = 0;
  for (const auto& [name, views] : ListCounts()) stored += views;
  EXPECT_EQ(stored, created);  // what it says it stored, and no more

  r = Cli({"bulk-upload", dir.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(Contains(r.out, std::to_string(total - created) + " created, " +
                                  std::to_string(created) + " skipped"))
      << r.out;
}

// A Kinect RGB + 16-bit depth TIFF pair with the sensor's intrinsics.
TEST_F(CliTest, ClassifiesAnRgbdImagePair) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/grabber_sequences/tiff");
  const fs::path dir = DataPath("pcl-scenes/grabber_sequences/tiff");
  const std::string stem = "frame_20121214T142255.814212";
  const std::string depth = (dir / (stem + "_depth.tiff")).string();
  const std::string color = (dir / (stem + "_rgb.tiff")).string();
  // Classify needs at least one model.
  ProcessResult r = Cli({"add-view", "--object", "can",
                         WriteView("can.pcd", Shape::kCylinder, 1)});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = Cli({"classify", "--json", "--depth-image", depth,
                         "--color-image", color, "--intrinsics",
                         "525,525,320,240", "--depth-unit", "0.001"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), 1u) << r.out;
  json j = json::parse(lines[0], nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << lines[0];
  EXPECT_EQ(j.at("file").get<std::string>(), depth);
  // The laptop and the box stand on the floor: a plane and objects on it.
  EXPECT_TRUE(j.contains("plane")) << lines[0];
  EXPECT_FALSE(j.at("objects").empty()) << lines[0];
}

// Robot software masks each object in its own images: --indices adds the
// input pixel indices to --json, --label-image writes a 16-bit PNG with the
// object's number per pixel; a cluster has no image to label.
TEST_F(CliTest, WritesEachObjectsPixelsAsIndicesAndALabelImage) {
  MUGSHOT_REQUIRE_DATA("mosd/learn0.pcd");
  const std::string frame = DataPath("mosd/learn0.pcd").string();
  ProcessResult r = Cli({"add-view", "--object", "can",
                         WriteView("can.pcd", Shape::kCylinder, 1)});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const fs::path labels = tmp_.path() / "labels";
  r = Cli({"classify", "--json", "--indices", "--label-image", labels.string(),
           frame});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), 1u) << r.out;
  json j = json::parse(lines[0], nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << lines[0];
  // learn0: two boxes apart on the table.
  ASSERT_GE(j.at("objects").size(), 2u) << lines[0];
  std::set<uint32_t> seen;
  for (const json& o : j.at("objects")) {
    const std::vector<uint32_t> idx = o.at("indices").get<std::vector<uint32_t>>();
    EXPECT_EQ(idx.size(), o.at("points").get<size_t>());
    for (uint32_t i : idx) {
      EXPECT_LT(i, 640u * 480u);
      EXPECT_TRUE(seen.insert(i).second) << "pixel " << i << " in two objects";
    }
  }
  // The PNG header: 640 x 480, 16-bit grey.
  std::ifstream png(labels / "learn0_labels.png", std::ios::binary);
  ASSERT_TRUE(png.good());
  unsigned char head[26] = {};
  png.read(reinterpret_cast<char*>(head), sizeof(head));
  ASSERT_EQ(png.gcount(), 26);
  EXPECT_EQ(std::string(reinterpret_cast<char*>(head + 12), 4), "IHDR");
  auto be32 = [&](int at) {
    return (uint32_t(head[at]) << 24) | (uint32_t(head[at + 1]) << 16) |
           (uint32_t(head[at + 2]) << 8) | uint32_t(head[at + 3]);
  };
  EXPECT_EQ(be32(16), 640u);
  EXPECT_EQ(be32(20), 480u);
  EXPECT_EQ(head[24], 16);  // bit depth
  EXPECT_EQ(head[25], 0);   // grey

  r = Cli({"classify", "--label-image", labels.string(), "--kind", "cluster",
           WriteView("box.pcd", Shape::kBox, 2)});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("needs an RGB-D frame"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace mugshot::testing

namespace mugshot::testing {
namespace {

// The Washington RGB-D crops of one sequence of an object, sorted.
std::vector<fs::path> CropViews(const std::string& object, int sequence) {
  std::vector<fs::path> out;
  const std::string prefix = object + "_" + std::to_string(sequence) + "_";
  for (const auto& e : fs::directory_iterator(DataPath("wrgbd") / object)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix, 0) == 0 && name.size() > 9 &&
        name.substr(name.size() - 9) == "_crop.png") {
      out.push_back(e.path());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// Object crops (colour, depth, mask, corner) are read as they come: as the
// masked cluster, and with --kind scene as the crop the server segments.
TEST_F(CliTest, ClassifiesObjectCropsAsClustersAndAsScenes) {
  MUGSHOT_REQUIRE_DATA("wrgbd");
  // A red apple and a white ball: different in colour and size.
  const std::vector<std::string> objects = {"apple_2", "ball_2"};
  std::vector<std::pair<std::string, std::string>> held_out;  // file, object
  for (const std::string& obj : objects) {
    std::vector<fs::path> views = CropViews(obj, 1);
    ASSERT_GE(views.size(), 20u) << obj;
    std::vector<std::string> args = {"add-view", "--object", obj};
    for (size_t i = 0; i < 20; i += 2) args.push_back(views[i].string());
    ProcessResult r = Cli(args);
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err << server_.log();
    held_out.emplace_back(views[11].string(), obj);  // between two trained
  }
  EXPECT_EQ(ListCounts(), (std::map<std::string, int>{{"apple_2", 10},
                                                      {"ball_2", 10}}));
  for (const std::string kind : {"cluster", "scene"}) {
    std::vector<std::string> args = {"classify", "--json", "--kind", kind};
    // The views were trained as masks; the server's own segmentation of the
    // crop keeps other pixels than the mask, so the unknown test (calibrated
    // on masks) is not what this checks.
    if (kind == "scene") args.push_back("--disable-unknown");
    for (const auto& [file, obj] : held_out) args.push_back(file);
    ProcessResult r = Cli(args);
    ASSERT_EQ(r.exit_code, 0) << kind << ": " << r.err;
    const std::vector<std::string> lines = Lines(r.out);
    ASSERT_EQ(lines.size(), held_out.size()) << r.out;
    for (size_t i = 0; i < lines.size(); ++i) {
      json j = json::parse(lines[i], nullptr, false);
      ASSERT_FALSE(j.is_discarded()) << lines[i];
      const json& objs = j.at("objects");
      ASSERT_FALSE(objs.empty()) << kind << ": " << lines[i];
      EXPECT_EQ(objs[0].at("label").get<std::string>(), held_out[i].second)
          << kind << ": " << lines[i];
      // An apple is 7-9 cm across, the ball 5-6 cm: the crop's background
      // (0.4 m behind) is not part of either.
      const double height = objs[0].at("geometry").at("height_m").get<double>();
      EXPECT_GT(height, 0.03) << kind << ": " << lines[i];
      EXPECT_LT(height, 0.11) << kind << ": " << lines[i];
    }
  }

  // A crop without its corner file: exit 2, naming the missing file, and
  // nothing stored.
  const fs::path broken = tmp_.path() / "lone";
  fs::create_directories(broken);
  const std::string stem = held_out[0].first.substr(
      0, held_out[0].first.size() - std::string("_crop.png").size());
  for (const char* suffix : {"_crop.png", "_depthcrop.png", "_maskcrop.png"}) {
    fs::copy_file(stem + suffix,
                  broken / (fs::path(stem).filename().string() + suffix));
  }
  const std::string lone =
      (broken / (fs::path(stem).filename().string() + "_crop.png")).string();
  ProcessResult r = Cli({"add-view", "--object", "apple_2", lone});
  EXPECT_EQ(r.exit_code, 2) << r.out << r.err;
  EXPECT_TRUE(Contains(r.err, "_loc.txt")) << r.err;
  EXPECT_EQ(ListCounts(), (std::map<std::string, int>{{"apple_2", 10},
                                                      {"ball_2", 10}}));
}

TEST_F(CliTest, CropClustersStandOnTheirPlaneAtEveryElevation) {
  MUGSHOT_REQUIRE_DATA("wrgbd");
  // One view stored so that the server classifies; what is checked is the
  // geometry the crop's plane gives.
  ASSERT_EQ(Cli({"add-view", "--object", "ball_2",
                 CropViews("ball_2", 1).front().string()})
                .exit_code,
            0)
      << server_.log();
  std::map<int, std::vector<double>> height;  // by sequence
  std::map<int, std::vector<double>> tilt;    // plane normal from the view axis
  for (int seq : {1, 4}) {
    std::vector<std::string> args = {"classify", "--json", "--kind", "cluster",
                                     "--disable-unknown"};
    const std::vector<fs::path> views = CropViews("ball_2", seq);
    ASSERT_GE(views.size(), 20u);
    for (size_t i = 0; i < 20; i += 4) args.push_back(views[i].string());
    ProcessResult r = Cli(args);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    for (const std::string& line : Lines(r.out)) {
      json j = json::parse(line, nullptr, false);
      ASSERT_FALSE(j.is_discarded()) << line;
      ASSERT_TRUE(j.contains("plane")) << line;
      const std::vector<double> n = j.at("plane").get<std::vector<double>>();
      ASSERT_EQ(n.size(), 4u);
      // The turntable lies below the camera, facing it.
      EXPECT_LT(n[1], -0.3) << line;
      EXPECT_LT(n[2], -0.3) << line;
      EXPECT_GT(n[3], 0.3) << line;
      tilt[seq].push_back(std::acos(-n[2]) * 180.0 / M_PI);
      const json& g = j.at("objects").at(0).at("geometry");
      EXPECT_TRUE(g.at("plane_known").get<bool>()) << line;
      height[seq].push_back(g.at("height_m").get<double>());
    }
  }
  auto mean = [](const std::vector<double>& v) {
    double s = 0.0;
    for (double x : v) s += x;
    return s / v.size();
  };
  // About 30 and 60 degrees above the turntable: the plane's normal is
  // nearer the view axis from higher up.
  EXPECT_GT(mean(tilt[1]), mean(tilt[4]) + 15.0);
  // A 5.5 cm ball is as tall from either elevation (along the camera's -y
  // axis it measures 4.5 cm from 30 degrees and 5.2 cm from 60).
  EXPECT_NEAR(mean(height[1]), 0.055, 0.005);
  EXPECT_NEAR(mean(height[4]), mean(height[1]), 0.003);
}

}  // namespace
}  // namespace mugshot::testing
