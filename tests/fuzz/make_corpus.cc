// Writes the fuzzers' seed corpora from real sensor frames, at run time into
// the build folder (the data is never copied into the repository):
//   make_corpus DATA_DIR OUT_DIR
// DATA_DIR is the shared data folder (pcl-scenes/...); OUT_DIR gets one
// sub-folder per fuzzer. Each seed starts with the parameter bytes that
// fuzzer reads (see the comment at the top of each fuzz_*.cc), so every
// seed decodes successfully and the fuzzer starts from deep inside the
// parsers.
//
// Sources: the first Kinect frame of grabber_sequences (organized 640x480,
// x y z rgba), cropped to a few small windows, and the milk carton clusters
// milk.pcd / milk_color.pcd.
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <type_traits>
#include <vector>

#include "mugshot/v1/mugshot.pb.h"
#include "mugshot/wire/codec.h"

namespace {

namespace fs = std::filesystem;
namespace wire = mugshot::wire;
namespace v1 = mugshot::v1;
using CloudRgba = pcl::PointCloud<pcl::PointXYZRGBA>;

constexpr const char* kFrame =
    "pcl-scenes/grabber_sequences/pcd/frame_20121214T142255.814212.pcd";
constexpr float kDepthUnit = 0.001f;

int g_written = 0;

[[noreturn]] void Die(const std::string& what) {
  std::fprintf(stderr, "make_corpus: %s\n", what.c_str());
  std::exit(1);
}

template <typename T>
T Must(mugshot::StatusOr<T> v, const char* what) {
  if (!v.ok()) Die(std::string(what) + ": " + v.status().ToString());
  return std::move(v).value();
}

void Write(const fs::path& dir, const std::string& name,
           const std::string& bytes) {
  fs::create_directories(dir);
  std::ofstream out(dir / name, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) Die("cannot write " + (dir / name).string());
  ++g_written;
}

void PutU8(std::string& s, uint8_t v) { s.push_back(static_cast<char>(v)); }
void PutU16(std::string& s, uint16_t v) {
  PutU8(s, v & 0xff);
  PutU8(s, v >> 8);
}
void PutU32(std::string& s, uint32_t v) {
  for (int i = 0; i < 4; ++i) PutU8(s, (v >> (8 * i)) & 0xff);
}
void PutF32(std::string& s, float f) {
  uint32_t b;
  std::memcpy(&b, &f, 4);
  PutU32(s, b);
}

// An x0,y0,w,h window of an organized cloud (still a pinhole projection:
// only the principal point moves).
CloudRgba Crop(const CloudRgba& c, uint32_t x0, uint32_t y0, uint32_t w,
               uint32_t h) {
  CloudRgba out;
  out.width = w;
  out.height = h;
  out.is_dense = false;
  out.points.reserve(size_t{w} * h);
  for (uint32_t y = y0; y < y0 + h; ++y)
    for (uint32_t x = x0; x < x0 + w; ++x) out.points.push_back(c.at(x, y));
  return out;
}

// Every step-th point: a small unorganized cluster.
template <typename P>
pcl::PointCloud<P> Subsample(const pcl::PointCloud<P>& c, size_t step) {
  pcl::PointCloud<P> out;
  for (size_t i = 0; i < c.size(); i += step) out.points.push_back(c.points[i]);
  out.width = static_cast<uint32_t>(out.points.size());
  out.height = 1;
  out.is_dense = true;
  return out;
}

wire::OrganizedFrame FrameOf(const CloudRgba& c) {
  const size_t n = c.size();
  std::vector<float> xyz(3 * n);
  std::vector<uint8_t> rgb(3 * n);
  for (size_t i = 0; i < n; ++i) {
    xyz[3 * i] = c.points[i].x;
    xyz[3 * i + 1] = c.points[i].y;
    xyz[3 * i + 2] = c.points[i].z;
    rgb[3 * i] = c.points[i].r;
    rgb[3 * i + 1] = c.points[i].g;
    rgb[3 * i + 2] = c.points[i].b;
  }
  return Must(wire::FrameFromOrganizedPoints(xyz.data(), rgb.data(), c.width,
                                             c.height, kDepthUnit),
              "frame from organized points");
}

template <typename P>
wire::Points PointsOf(const pcl::PointCloud<P>& c, bool color) {
  wire::Points p;
  for (const auto& q : c.points) {
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z))
      continue;
    p.xyz.insert(p.xyz.end(), {q.x, q.y, q.z});
    if constexpr (!std::is_same_v<P, pcl::PointXYZ>) {
      if (color) p.rgb.insert(p.rgb.end(), {q.r, q.g, q.b});
    }
  }
  return p;
}

std::string Prefixed(uint8_t codec, uint32_t w, uint32_t h,
                     const std::string& payload) {
  std::string s;
  PutU8(s, codec);
  PutU16(s, static_cast<uint16_t>(w));
  PutU16(s, static_cast<uint16_t>(h));
  return s + payload;
}

void FillFrame(const wire::OrganizedFrame& f, v1::DepthEncoding de,
               v1::ColorEncoding ce, v1::RgbdFrame* out) {
  out->set_width(f.depth.width);
  out->set_height(f.depth.height);
  out->set_fx(f.intrinsics.fx);
  out->set_fy(f.intrinsics.fy);
  out->set_cx(f.intrinsics.cx);
  out->set_cy(f.intrinsics.cy);
  out->set_depth_unit_m(kDepthUnit);
  out->set_depth_encoding(de);
  out->set_depth(Must(wire::EncodeDepth(f.depth, de == v1::DEPTH_ENCODING_RVL
                                                     ? wire::DepthCodec::kRvl
                                                     : wire::DepthCodec::kZstd),
                      "encode depth"));
  out->set_color_encoding(ce);
  if (ce == v1::COLOR_ENCODING_JPEG)
    out->set_color(Must(wire::EncodeColor(f.color, wire::ColorCodec::kJpeg, 80),
                        "jpeg"));
  if (ce == v1::COLOR_ENCODING_PNG)
    out->set_color(Must(wire::EncodeColor(f.color, wire::ColorCodec::kPng),
                        "png"));
  if (ce == v1::COLOR_ENCODING_ZSTD)
    out->set_color(Must(wire::EncodeColor(f.color, wire::ColorCodec::kZstd),
                        "zstd colour"));
}

void FillCluster(const wire::Points& p, bool plane, v1::PackedCluster* out) {
  out->set_point_count(static_cast<uint32_t>(p.size()));
  out->set_quantum_m(0.001f);
  out->set_data(Must(wire::EncodeCluster(p, 0.001f), "encode cluster"));
  if (plane) {
    // Roughly the floor of the milk scene: y-up camera frame, 0.8 m away.
    for (float v : {0.0f, -0.8f, -0.6f, 0.9f}) out->add_plane(v);
  }
}

std::string Tagged(uint8_t tag, const google::protobuf::Message& m) {
  std::string s;
  PutU8(s, tag);
  return s + m.SerializeAsString();
}

template <typename CloudT>
void SavePcd(const fs::path& dir, const std::string& name, const CloudT& c,
             int mode) {
  fs::create_directories(dir);
  pcl::PCDWriter w;
  const std::string path = (dir / name).string();
  const int rc = mode == 0   ? w.writeASCII(path, c)
                 : mode == 1 ? w.writeBinary(path, c)
                             : w.writeBinaryCompressed(path, c);
  if (rc != 0) Die("cannot write " + path);
  ++g_written;
}

// use_camera = false is PCL's other layout: obj_info num_cols / num_rows and
// a range_grid element instead of the camera element.
template <typename CloudT>
void SavePly(const fs::path& dir, const std::string& name, const CloudT& c,
             bool binary, bool use_camera = true) {
  fs::create_directories(dir);
  const std::string path = (dir / name).string();
  pcl::PLYWriter w;
  if (w.write(path, c, binary, use_camera) != 0) Die("cannot write " + path);
  ++g_written;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) Die("usage: make_corpus DATA_DIR OUT_DIR");
  const fs::path data(argv[1]), out(argv[2]);
  CloudRgba frame;
  if (pcl::io::loadPCDFile((data / kFrame).string(), frame) != 0 ||
      frame.height != 480) {
    Die("cannot read " + (data / kFrame).string());
  }
  pcl::PointCloud<pcl::PointXYZ> milk;
  CloudRgba milk_color;
  if (pcl::io::loadPCDFile((data / "pcl-scenes/milk.pcd").string(), milk) !=
          0 ||
      pcl::io::loadPCDFile((data / "pcl-scenes/milk_color.pcd").string(),
                           milk_color) != 0) {
    Die("cannot read the milk clusters");
  }

  // Windows over the laptop and the box (the frame's centre) and a corner.
  const CloudRgba c160 = Crop(frame, 240, 180, 160, 120);
  const CloudRgba c64 = Crop(frame, 288, 216, 64, 48);
  const CloudRgba c32 = Crop(frame, 300, 230, 32, 24);
  const wire::OrganizedFrame f640 = FrameOf(frame), f160 = FrameOf(c160),
                             f64 = FrameOf(c64);

  // --- wire_depth: [codec] [w] [h] payload
  {
    const fs::path d = out / "fuzz_wire_depth";
    Write(d, "rvl_640x480", Prefixed(0, 640, 480,
                                     Must(wire::EncodeDepth(
                                              f640.depth, wire::DepthCodec::kRvl),
                                          "rvl")));
    for (const auto* f : {&f160, &f64}) {
      const std::string size =
          std::to_string(f->depth.width) + "x" + std::to_string(f->depth.height);
      Write(d, "rvl_" + size,
            Prefixed(0, f->depth.width, f->depth.height,
                     Must(wire::EncodeDepth(f->depth, wire::DepthCodec::kRvl),
                          "rvl")));
      Write(d, "zstd_" + size,
            Prefixed(1, f->depth.width, f->depth.height,
                     Must(wire::EncodeDepth(f->depth, wire::DepthCodec::kZstd),
                          "zstd depth")));
    }
  }
  // --- wire_color: [codec 0 none 1 jpeg 2 png 3 zstd] [w] [h] payload
  {
    const fs::path d = out / "fuzz_wire_color";
    Write(d, "none", Prefixed(0, 64, 48, ""));
    for (const auto* f : {&f160, &f64}) {
      const uint32_t w = f->color.width, h = f->color.height;
      const std::string size = std::to_string(w) + "x" + std::to_string(h);
      Write(d, "jpeg_" + size,
            Prefixed(1, w, h,
                     Must(wire::EncodeColor(f->color, wire::ColorCodec::kJpeg,
                                            80),
                          "jpeg")));
      Write(d, "png_" + size,
            Prefixed(2, w, h,
                     Must(wire::EncodeColor(f->color, wire::ColorCodec::kPng),
                          "png")));
      Write(d, "zstd_" + size,
            Prefixed(3, w, h,
                     Must(wire::EncodeColor(f->color, wire::ColorCodec::kZstd),
                          "zstd colour")));
    }
  }
  // --- wire_cluster: [count u32] [quantum f32] payload
  const wire::Points milk_xyz = PointsOf(milk, false);
  const wire::Points milk_rgb = PointsOf(Subsample(milk_color, 7), true);
  {
    const fs::path d = out / "fuzz_wire_cluster";
    struct Seed {
      const char* name;
      const wire::Points* pts;
      float quantum;
    };
    for (const Seed& s : {Seed{"milk_xyz_1mm", &milk_xyz, 0.001f},
                          Seed{"milk_rgb_1mm", &milk_rgb, 0.001f},
                          Seed{"milk_rgb_5mm", &milk_rgb, 0.005f}}) {
      std::string b;
      PutU32(b, static_cast<uint32_t>(s.pts->size()));
      PutF32(b, s.quantum);
      Write(d, s.name,
            b + Must(wire::EncodeCluster(*s.pts, s.quantum), "cluster"));
    }
  }
  // --- server_request: [0 classify | 1 add view] serialized request
  {
    const fs::path d = out / "fuzz_server_request";
    v1::ClassifyRequest a;
    FillFrame(f160, v1::DEPTH_ENCODING_RVL, v1::COLOR_ENCODING_JPEG,
              a.mutable_cloud()->mutable_frame());
    Write(d, "classify_frame_rvl_jpeg", Tagged(0, a));

    v1::ClassifyRequest b;
    FillFrame(f64, v1::DEPTH_ENCODING_ZSTD, v1::COLOR_ENCODING_PNG,
              b.mutable_cloud()->mutable_frame());
    b.mutable_cloud()->set_kind(v1::Cloud::KIND_SCENE);
    b.mutable_options()->set_metric(v1::METRIC_L1);
    b.mutable_options()->set_stages(v1::STAGES_VFH_GEOMETRY);
    b.mutable_options()->set_k(5);
    b.mutable_options()->set_max_objects(3);
    b.mutable_options()->set_include_indices(true);
    Write(d, "classify_frame_zstd_png_options", Tagged(0, b));

    v1::ClassifyRequest c;
    FillCluster(milk_rgb, true, c.mutable_cloud()->mutable_cluster());
    c.mutable_cloud()->set_kind(v1::Cloud::KIND_CLUSTER);
    Write(d, "classify_cluster_plane", Tagged(0, c));

    v1::AddViewRequest e;
    e.set_object("milk");
    (*e.mutable_metadata())["source"] = "pcl-scenes/milk_color.pcd";
    (*e.mutable_metadata())["view"] = "0";
    FillCluster(milk_rgb, false, e.mutable_cloud()->mutable_cluster());
    Write(d, "add_view_cluster_metadata", Tagged(1, e));

    v1::AddViewRequest g;
    g.set_object(u8"caf\u00e9 bo\u00eete");
    FillFrame(f64, v1::DEPTH_ENCODING_RVL, v1::COLOR_ENCODING_NONE,
              g.mutable_cloud()->mutable_frame());
    Write(d, "add_view_frame_depth_only", Tagged(1, g));

    v1::AddViewRequest z;
    z.set_object("box");
    FillFrame(f64, v1::DEPTH_ENCODING_ZSTD, v1::COLOR_ENCODING_ZSTD,
              z.mutable_cloud()->mutable_frame());
    Write(d, "add_view_frame_zstd_zstd", Tagged(1, z));
  }
  // --- cli_pcd / cli_ply: whole files
  {
    const pcl::PointCloud<pcl::PointXYZRGBA> small_rgba =
        Subsample(milk_color, 70);
    const pcl::PointCloud<pcl::PointXYZ> small_xyz = Subsample(milk, 70);
    pcl::PointCloud<pcl::PointXYZRGB> small_rgb;
    for (const auto& p : small_rgba.points) {
      pcl::PointXYZRGB q;
      q.x = p.x, q.y = p.y, q.z = p.z, q.r = p.r, q.g = p.g, q.b = p.b;
      small_rgb.points.push_back(q);
    }
    small_rgb.width = static_cast<uint32_t>(small_rgb.size());
    small_rgb.height = 1;

    const fs::path pcd = out / "fuzz_cli_pcd";
    SavePcd(pcd, "frame32x24_ascii.pcd", c32, 0);
    SavePcd(pcd, "frame32x24_binary.pcd", c32, 1);
    SavePcd(pcd, "frame32x24_compressed.pcd", c32, 2);
    SavePcd(pcd, "milk_xyz_ascii.pcd", small_xyz, 0);
    SavePcd(pcd, "milk_rgb_binary.pcd", small_rgb, 1);
    SavePcd(pcd, "milk_rgba_compressed.pcd", small_rgba, 2);

    const fs::path ply = out / "fuzz_cli_ply";
    SavePly(ply, "frame32x24_ascii.ply", c32, false);
    SavePly(ply, "frame32x24_binary.ply", c32, true);
    SavePly(ply, "milk_xyz_ascii.ply", small_xyz, false);
    SavePly(ply, "milk_rgb_binary.ply", small_rgb, true);
    SavePly(ply, "milk_rgb_ascii.ply", small_rgb, false);
    SavePly(ply, "frame32x24_range_grid_ascii.ply", c32, false, false);
    SavePly(ply, "frame32x24_range_grid_binary.ply", c32, true, false);
  }
  std::printf("[figure] fuzz seed corpus: %d files from real frames in %s\n",
              g_written, out.c_str());
  return 0;
}
