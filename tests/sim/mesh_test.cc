#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "mugshot/sim/mesh.h"
#include "mugshot/sim/objects.h"

namespace mugshot::sim {
namespace {

namespace fs = std::filesystem;

class MeshIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           ("mugshot_sim_mesh_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path Write(const std::string& name, const std::string& bytes) {
    const fs::path p = dir_ / name;
    std::ofstream f(p, std::ios::binary);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    return p;
  }

  fs::path dir_;
};

// A unit cube with six quads and vertex colours, written by hand.
const char kAsciiCubePly[] =
    "ply\r\n"
    "format ascii 1.0\n"
    "comment hand-written\n"
    "element vertex 8\n"
    "property float x\nproperty float y\nproperty float z\n"
    "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    "element face 6\n"
    "property list uchar int vertex_indices\n"
    "end_header\n"
    "0 0 0 255 0 0\n1 0 0 255 0 0\n1 1 0 255 0 0\n0 1 0 255 0 0\n"
    "0 0 1 0 0 255\n1 0 1 0 0 255\n1 1 1 0 0 255\n0 1 1 0 0 255\n"
    "4 0 1 2 3\n4 4 5 6 7\n4 0 1 5 4\n4 1 2 6 5\n4 2 3 7 6\n4 3 0 4 7\n";

TEST_F(MeshIoTest, LoadsAsciiPlyQuadsAsTriangles) {
  auto mesh = LoadMesh(Write("cube.ply", kAsciiCubePly));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertices.size(), 8u);
  EXPECT_EQ(mesh->faces.size(), 12u);
  ASSERT_EQ(mesh->vertex_colors.size(), 8u);
  EXPECT_FLOAT_EQ(mesh->vertex_colors[0].x(), 1.0f);
  EXPECT_FLOAT_EQ(mesh->vertex_colors[7].z(), 1.0f);
  EXPECT_FLOAT_EQ(mesh->vertex_colors[7].x(), 0.0f);
  EXPECT_TRUE(mesh->MaxCorner().isApprox(Eigen::Vector3f(1, 1, 1)));
}

void Put(std::string* s, const void* p, size_t n, bool swap) {
  std::string b(static_cast<const char*>(p), n);
  if (swap) std::reverse(b.begin(), b.end());
  *s += b;
}

// One triangle, plus an unknown element with a list that must be skipped.
std::string BinaryPly(bool big_endian, int bad_index = -1) {
  std::string s = std::string("ply\nformat ") +
                  (big_endian ? "binary_big_endian" : "binary_little_endian") +
                  " 1.0\n"
                  "element vertex 3\n"
                  "property double x\nproperty double y\nproperty double z\n"
                  "property float confidence\n"
                  "element face 1\n"
                  "property list uchar uint vertex_indices\n"
                  "element extra 2\n"
                  "property list ushort short values\n"
                  "end_header\n";
  const bool swap = big_endian;  // the test host is little endian (x86/arm)
  const double v[3][3] = {{0, 0, 0}, {0.1, 0, 0}, {0, 0.2, 0.3}};
  for (const auto& p : v) {
    for (double c : p) Put(&s, &c, 8, swap);
    const float conf = 0.5f;
    Put(&s, &conf, 4, swap);
  }
  s.push_back(3);
  for (uint32_t i : {0u, 1u, bad_index >= 0 ? static_cast<uint32_t>(bad_index) : 2u}) {
    Put(&s, &i, 4, swap);
  }
  for (int e = 0; e < 2; ++e) {
    const uint16_t n = 2;
    Put(&s, &n, 2, swap);
    for (int16_t x : {int16_t{7}, int16_t{-7}}) Put(&s, &x, 2, swap);
  }
  return s;
}

TEST_F(MeshIoTest, LoadsBinaryPlyBothEndiannesses) {
  for (bool be : {false, true}) {
    auto mesh = LoadMesh(Write(be ? "be.ply" : "le.ply", BinaryPly(be)));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    ASSERT_EQ(mesh->vertices.size(), 3u);
    ASSERT_EQ(mesh->faces.size(), 1u);
    EXPECT_FLOAT_EQ(mesh->vertices[1].x(), 0.1f);
    EXPECT_FLOAT_EQ(mesh->vertices[2].z(), 0.3f);
    EXPECT_EQ(mesh->faces[0], Eigen::Vector3i(0, 1, 2));
    EXPECT_TRUE(mesh->vertex_colors.empty());
  }
}

TEST_F(MeshIoTest, LoadsObjWithSlashesNegativeIndicesAndColours) {
  const char obj[] =
      "# a square and a triangle\n"
      "mtllib none.mtl\no thing\n"
      "v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 1 1 0 0 1 0\nv 0 1 0 0 1 0\n"
      "vt 0 0\nvn 0 0 1\n"
      "f 1/1/1 2/1/1 3/1/1 4/1/1\n"
      "v 0 0 1 0 0 1\n"
      "f -1 -4//1 -3\n"
      "s off\n";
  auto mesh = LoadMesh(Write("thing.OBJ", obj));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertices.size(), 5u);
  ASSERT_EQ(mesh->faces.size(), 3u);
  EXPECT_EQ(mesh->faces[2], Eigen::Vector3i(4, 1, 2));
  ASSERT_EQ(mesh->vertex_colors.size(), 5u);
  EXPECT_FLOAT_EQ(mesh->vertex_colors[4].z(), 1.0f);
}

TEST_F(MeshIoTest, RoundTripsPlyBinaryPlyAsciiAndObj) {
  auto cow = ObjectByName("cow_mug");
  ASSERT_TRUE(cow.ok());
  ASSERT_FALSE(cow->face_colors.empty());
  Mesh vc = MakeEllipsoid({0.1f, 0.2f, 0.3f}, {0.5f, 0.5f, 0.5f}, 10, 6);
  vc.vertex_colors.resize(vc.vertices.size());
  for (size_t i = 0; i < vc.vertices.size(); ++i) {
    vc.vertex_colors[i] = Eigen::Vector3f(i % 2, 0.5f, 1.0f);
  }
  struct Case {
    const Mesh* mesh;
    std::string name;
    bool ascii;
  };
  for (const Case& c : {Case{&*cow, "cow.ply", false}, Case{&*cow, "cow_a.ply", true},
                        Case{&*cow, "cow.obj", false}, Case{&vc, "vc.ply", false},
                        Case{&vc, "vc.obj", false}}) {
    SCOPED_TRACE(c.name);
    ASSERT_TRUE(SaveMesh(*c.mesh, dir_ / c.name, c.ascii).ok());
    auto back = LoadMesh(dir_ / c.name);
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->vertices.size(), c.mesh->vertices.size());
    ASSERT_EQ(back->faces.size(), c.mesh->faces.size());
    for (size_t i = 0; i < back->vertices.size(); ++i) {
      ASSERT_LT((back->vertices[i] - c.mesh->vertices[i]).norm(), 1e-6f);
    }
    for (size_t f = 0; f < back->faces.size(); ++f) {
      ASSERT_EQ(back->faces[f], c.mesh->faces[f]);
    }
    const bool obj = c.name.find(".obj") != std::string::npos;
    if (!obj && !c.mesh->face_colors.empty()) {
      ASSERT_EQ(back->face_colors.size(), c.mesh->face_colors.size());
      for (size_t f = 0; f < back->faces.size(); ++f) {
        ASSERT_LT((back->face_colors[f] - c.mesh->face_colors[f]).cwiseAbs().maxCoeff(),
                  0.5f / 255 + 1e-6f);
      }
    }
    if (!c.mesh->vertex_colors.empty()) {
      ASSERT_EQ(back->vertex_colors.size(), c.mesh->vertex_colors.size());
      EXPECT_LT((back->vertex_colors[1] - c.mesh->vertex_colors[1]).norm(), 0.01f);
    }
  }
}

TEST_F(MeshIoTest, BadFilesGiveErrorsNotCrashes) {
  EXPECT_EQ(LoadMesh(dir_ / "missing.ply").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(LoadMesh(Write("mesh.stl", "solid x\n")).status().code(),
            StatusCode::kInvalidArgument);
  const std::string header_ok =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  struct Bad {
    std::string name, bytes;
  };
  const std::string le = BinaryPly(false);
  const Bad bad[] = {
      {"empty.ply", ""},
      {"nomagic.ply", "plx\nformat ascii 1.0\nend_header\n"},
      {"noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"},
      {"noformat.ply", "ply\nelement vertex 0\nend_header\n"},
      {"badtype.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n"},
      {"index.ply", header_ok + "0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n"},
      {"negindex.ply", header_ok + "0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n"},
      {"short.ply", header_ok + "0 0 0\n1 0 0\n"},
      {"nan.ply", header_ok + "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n"},
      {"word.ply", header_ok + "0 0 zero\n1 0 0\n0 1 0\n3 0 1 2\n"},
      {"huge.ply",
       "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n"
       "property float x\nproperty float y\nproperty float z\nend_header\n"
       "\x01\x02\x03\x04"},
      {"truncated.ply", le.substr(0, le.size() - 9)},
      {"binindex.ply", BinaryPly(false, 3)},
      {"nofaces.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                      "property float y\nproperty float z\nend_header\n0 0 0\n"},
      {"faces_first.ply",
       "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n"
       "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
       "end_header\n3 0 1 2\n0 0 0\n1 0 0\n0 1 0\n"},
      {"range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n"},
      {"zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"},
      {"rel.obj", "v 0 0 0\nf -1 -2 -3\n"},
      {"two.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n"},
      {"vnum.obj", "v 0 0\n"},
      {"vword.obj", "v 0 a 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"},
      {"inf.obj", "v 0 inf 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"},
      {"nofaces.obj", "v 0 0 0\n"},
      {"binary.obj", std::string("\x00\xff\x13v f\x00", 7)},
  };
  for (const Bad& b : bad) {
    auto mesh = LoadMesh(Write(b.name, b.bytes));
    EXPECT_FALSE(mesh.ok()) << b.name;
    EXPECT_EQ(mesh.status().code(), StatusCode::kInvalidArgument)
        << b.name << ": " << mesh.status();
  }
  EXPECT_EQ(LoadMesh(dir_).status().code(), StatusCode::kInvalidArgument);
}

TEST(MeshTest, ValidateAndAppend) {
  Mesh m = MakeBox({1, 2, 3}, {1, 0, 0}, 0);
  EXPECT_EQ(m.vertices.size(), 24u);
  EXPECT_EQ(m.faces.size(), 12u);
  EXPECT_TRUE(m.Validate().ok());
  EXPECT_TRUE(m.MinCorner().isApprox(Eigen::Vector3f(-0.5f, -1, -1.5f)));
  Mesh bad = m;
  bad.faces[3][1] = 24;
  EXPECT_EQ(bad.Validate().code(), StatusCode::kInvalidArgument);
  bad = m;
  bad.vertex_colors.resize(3);
  EXPECT_EQ(bad.Validate().code(), StatusCode::kInvalidArgument);

  // Appending a differently coloured mesh keeps both colours per face.
  Mesh green = MakeBox({1, 1, 1}, {0, 1, 0}, 0);
  m.Append(green, Eigen::Affine3f(Eigen::Translation3f(5, 0, 0)));
  ASSERT_TRUE(m.Validate().ok());
  ASSERT_EQ(m.face_colors.size(), 24u);
  EXPECT_EQ(m.face_colors[0], Eigen::Vector3f(1, 0, 0));
  EXPECT_EQ(m.face_colors[23], Eigen::Vector3f(0, 1, 0));
  EXPECT_FLOAT_EQ(m.MaxCorner().x(), 5.5f);
  NormalizeToBase(m);
  EXPECT_FLOAT_EQ(m.MinCorner().z(), 0.0f);
  EXPECT_NEAR(m.MinCorner().x() + m.MaxCorner().x(), 0.0f, 1e-6f);
}

}  // namespace
}  // namespace mugshot::sim
