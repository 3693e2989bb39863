// The wire payloads as this release encodes them, committed under
// tests/wire/golden, with the exact values they must decode to. A change to
// the encoder and decoder made together passes every round trip and still
// breaks every deployed client (and every stored content hash); these fail.
// When a change of format is deliberate, it is a new version of the wire
// format: write new files with MUGSHOT_WRITE_GOLDEN=1 and say so in the
// release notes.
#include <gtest/gtest.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "golden.h"
#include "mugshot/wire/codec.h"

namespace mugshot::wire {
namespace {

// The committed bytes of tests/wire/golden/<name> (see golden.h).
std::string Golden(const std::string& name, const std::string& fresh) {
  const std::optional<std::string> bytes =
      testing::ReadGolden("wire/golden/" + name, fresh);
  EXPECT_TRUE(bytes) << "missing " << testing::GoldenPath("wire/golden/" + name);
  return bytes.value_or("");
}

// Depth counts chosen to hit every RVL case: runs of zeros, small and large
// deltas both ways, the largest count.
DepthImage Depth() {
  DepthImage d;
  d.width = 5;
  d.height = 3;
  d.data = {0,    0,    1000, 1001, 999,  //
            0,    5000, 65535, 1,   0,    //
            1200, 1200, 1200, 0,    0};
  return d;
}

ColorImage Color() {
  ColorImage c;
  c.width = 3;
  c.height = 2;
  c.rgb = {255, 0, 0, 0, 255, 0, 0, 0, 255, 10, 20, 30, 128, 128, 128, 0, 0, 0};
  return c;
}

// Millimetre-exact positions, so that they survive the 1 mm quantum as is.
Points Cluster() {
  Points p;
  p.xyz = {0.0f, 0.0f, 1.0f, -0.25f, 0.125f, 0.75f, 1.5f, -2.0f, 3.0f,
           0.001f, -0.001f, 0.5f};
  p.rgb = {1, 2, 3, 250, 251, 252, 0, 0, 0, 128, 64, 32};
  return p;
}

TEST(WireGoldenTest, RvlDepthDecodesToItsValuesAndEncodesToItsBytes) {
  auto fresh = EncodeDepth(Depth(), DepthCodec::kRvl);
  ASSERT_TRUE(fresh.ok());
  const std::string bytes = Golden("depth_5x3.rvl", *fresh);
  auto d = DecodeDepth(bytes, DepthCodec::kRvl, 5, 3);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->data, Depth().data);
  // RVL has one encoding of an image: the encoder must still produce it.
  EXPECT_EQ(*fresh, bytes);
}

TEST(WireGoldenTest, ZstdDepthDecodesToItsValues) {
  auto fresh = EncodeDepth(Depth(), DepthCodec::kZstd);
  ASSERT_TRUE(fresh.ok());
  const std::string bytes = Golden("depth_5x3.zst", *fresh);
  auto d = DecodeDepth(bytes, DepthCodec::kZstd, 5, 3);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->data, Depth().data);
}

TEST(WireGoldenTest, PngAndZstdColourDecodeToTheirValues) {
  for (const auto& [codec, name] :
       {std::pair{ColorCodec::kPng, "color_3x2.png"},
        std::pair{ColorCodec::kZstd, "color_3x2.zst"}}) {
    auto fresh = EncodeColor(Color(), codec);
    ASSERT_TRUE(fresh.ok()) << name;
    const std::string bytes = Golden(name, *fresh);
    auto c = DecodeColor(bytes, codec, 3, 2);
    ASSERT_TRUE(c.ok()) << name << ": " << c.status().ToString();
    EXPECT_EQ(c->rgb, Color().rgb) << name;
  }
}

TEST(WireGoldenTest, ClusterDecodesToItsPointsAndEncodesToItsBytes) {
  auto fresh = EncodeCluster(Cluster(), 0.001f);
  ASSERT_TRUE(fresh.ok());
  const std::string bytes = Golden("cluster_4.bin", *fresh);
  auto p = DecodeCluster(bytes, 4, 0.001f);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  ASSERT_EQ(p->xyz.size(), Cluster().xyz.size());
  for (std::size_t i = 0; i < p->xyz.size(); ++i) {
    EXPECT_NEAR(p->xyz[i], Cluster().xyz[i], 1e-6) << i;
  }
  EXPECT_EQ(p->rgb, Cluster().rgb);
  // The encoding is canonical and its bytes are the stored views' content
  // hash (database dedup): other bytes for the same points would store a
  // re-uploaded view twice.
  EXPECT_EQ(*fresh, bytes);
  EXPECT_EQ(ContentHash(*fresh), ContentHash(bytes));
}

}  // namespace
}  // namespace mugshot::wire
