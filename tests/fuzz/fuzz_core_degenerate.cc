// Fuzzes the cost and the contracts of the core's PCL stages on clouds made
// to be degenerate: every point in one place, on one line or one plane, a
// whole cloud inside one voxel, NaN and Inf among the points, organized
// frames of random depth. The bytes are not a cloud but a recipe for one
// (structure-aware: a mutation changes the shape, the size or the scale of
// the cloud, not its serialization), so that a few dozen bytes describe
// 200k points. Each cloud goes through the public entry points the server
// runs on a request: ComputeDescriptors, DropBackground (the pre-segmented
// cluster's background drop), SegmentScene, RecognizeScene and
// RecognizeCluster against a small ModelSet, with default options.
// libFuzzer's -timeout (deploy/fuzz.sh: 25 s per input, ASan build) is the
// cost bound: a recipe that takes longer is a finding, as is a crash, a
// sanitizer report or a broken contract below.
//
// Input, read in this order (fuzz::Input; missing bytes read as 0):
//   u8   pattern % 5: 0 coincident, 1 collinear, 2 planar sheet, 3 random
//        box, 4 a tilted plane with a few box-shaped objects on it
//   u8   flags: bit 0 organized, bit 1 pinhole depth image (with bit 0),
//        bit 2 colourless (all black), bit 3 two threads, bits 4-5 plane
//        given to ComputeDescriptors / RecognizeCluster: 0 none, 1 the
//        recipe's own plane, 2 the plane read below, 3 none
//   u32  points % (kMaxPoints + 1) (unorganized clouds)
//   u16  width % 640 + 1, u16 height % 480 + 1 (organized clouds)
//   u8   extent: 2^(b % 48 - 32) m, from ~2e-10 m to 32 km
//   3 x f32  centre x, y, z in metres (non-finite = 0, 0, 1; clamped to
//        +-kMaxCoordinate, about what a packed cluster can reach)
//   u8   share of the points made non-finite, b / 255 (NaN, +Inf or -Inf in
//        one or all coordinates)
//   u32  seed of the positions, colours and non-finite picks
//   u8   stages to run, bit i = stage i (0 = all): ComputeDescriptors,
//        DropBackground, SegmentScene, RecognizeScene, RecognizeCluster
//   u16  cancel after this many polls of the cancellation hook (0 = never)
//   u8   objects on the plane (pattern 4), b % 8
//   4 x f32  a plane (flags bits 4-5 = 2)
//
// Contracts checked: every call returns OK or its documented error codes
// (and kDeadlineExceeded once the hook said so, never after it did not);
// indices are in range, ascending where documented, and name finite input
// points; descriptors have 308 finite VFH bins summing to 1, finite
// geometry; a segmented plane has |n| = 1 and d >= 0; objects largest first.
// MUGSHOT_FUZZ_VERBOSE=1 prints the recipe and each stage's time and
// status.
#include <pcl/console/print.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <initializer_list>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fuzz_util.h"
#include "mugshot/core/classifier.h"
#include "mugshot/core/cloud.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/pipeline.h"
#include "mugshot/core/segmentation.h"
#include "mugshot/core/status.h"

namespace {

using mugshot::Cloud;
using mugshot::Point;
using mugshot::StatusCode;

// Bounded so an unorganized cloud costs about what a VGA frame (307k) does;
// the server accepts 5M cluster points, which hostile_test and
// cost_bound_test send through the real server.
constexpr uint32_t kMaxPoints = 200'000;
constexpr uint32_t kMaxWidth = 640;
constexpr uint32_t kMaxHeight = 480;
// A packed cluster's coordinates are int32 multiples of a quantum of at
// most 0.1 m (server/convert.cc), so about 2.1e8 m at most.
constexpr float kMaxCoordinate = 2.2e8f;

enum class Pattern { kCoincident, kCollinear, kSheet, kRandomBox, kScene };

struct Recipe {
  Pattern pattern = Pattern::kCoincident;
  bool organized = false;
  bool pinhole = false;
  bool colourless = false;
  int threads = 1;
  int plane_mode = 0;
  uint32_t points = 0;
  uint32_t width = 1, height = 1;
  float extent_m = 1.0f;
  Eigen::Vector3f centre = Eigen::Vector3f(0, 0, 1);
  float nonfinite_share = 0.0f;
  uint32_t seed = 0;
  unsigned stages = 0x1f;
  unsigned cancel_after = 0;
  int objects = 0;
  Eigen::Vector4f plane = Eigen::Vector4f::Zero();
};

float Sane(float v, float fallback) {
  if (!std::isfinite(v)) return fallback;
  return std::clamp(v, -kMaxCoordinate, kMaxCoordinate);
}

Recipe Decode(const uint8_t* data, size_t size) {
  mugshot::fuzz::Input in(data, size);
  Recipe r;
  r.pattern = static_cast<Pattern>(in.U8() % 5);
  const uint8_t flags = in.U8();
  r.organized = flags & 1;
  r.pinhole = r.organized && (flags & 2);
  r.colourless = flags & 4;
  r.threads = (flags & 8) ? 2 : 1;
  r.plane_mode = (flags >> 4) & 3;
  r.points = in.U32() % (kMaxPoints + 1);
  r.width = in.U16() % kMaxWidth + 1;
  r.height = in.U16() % kMaxHeight + 1;
  r.extent_m = std::ldexp(1.0f, in.U8() % 48 - 32);
  const float x = in.F32(), y = in.F32(), z = in.F32();
  r.centre = Eigen::Vector3f(Sane(x, 0), Sane(y, 0), Sane(z, 1));
  r.nonfinite_share = in.U8() / 255.0f;
  r.seed = in.U32();
  r.stages = in.U8() & 0x1f;
  if (r.stages == 0) r.stages = 0x1f;
  r.cancel_after = in.U16();
  r.objects = in.U8() % 8;
  for (int i = 0; i < 4; ++i) r.plane[i] = in.F32();
  return r;
}

// splitmix64: the same stream on every platform and standard library (the
// <random> distributions are not), so a saved input replays the same cloud.
class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed) {}
  uint64_t Next() {
    uint64_t z = (s_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, 1).
  float Unit() { return static_cast<float>(Next() >> 40) * 0x1p-24f; }
  float Signed() { return 2.0f * Unit() - 1.0f; }
  Eigen::Vector3f Direction() {
    Eigen::Vector3f d(Signed(), Signed(), Signed());
    return d.norm() > 1e-3f ? d.normalized() : Eigen::Vector3f::UnitX();
  }

 private:
  uint64_t s_;
};

// The scene pattern's support: tilted towards the sensor like a table seen
// from above, through the centre.
Eigen::Vector4f ScenePlane(const Recipe& r) {
  const Eigen::Vector3f n = Eigen::Vector3f(0.0f, -0.8f, -0.6f).normalized();
  Eigen::Vector4f p(n.x(), n.y(), n.z(), -n.dot(r.centre));
  if (p[3] < 0) p = -p;
  return p;
}

// Position of the i-th of n points of an unorganized pattern.
Eigen::Vector3f PatternPoint(const Recipe& r, size_t i, size_t n, Rng& rng,
                             const Eigen::Vector3f& dir,
                             const Eigen::Matrix3f& frame) {
  const float e = r.extent_m;
  switch (r.pattern) {
    case Pattern::kCoincident:
      return r.centre;
    case Pattern::kCollinear:
      return r.centre + dir * (e * static_cast<float>(i) /
                               static_cast<float>(std::max<size_t>(n, 1)));
    case Pattern::kSheet:
      return r.centre + frame.col(0) * (e * rng.Signed()) +
             frame.col(1) * (e * rng.Signed());
    case Pattern::kRandomBox:
      return r.centre +
             Eigen::Vector3f(rng.Signed(), rng.Signed(), rng.Signed()) *
                 (0.5f * e);
    case Pattern::kScene: {
      // u, v span the plane; up is its normal, towards the sensor. 70 % of
      // the points on the plane, the rest in the objects' boxes.
      const Eigen::Vector3f up = ScenePlane(r).head<3>();
      const Eigen::Vector3f u = up.unitOrthogonal();
      const Eigen::Vector3f v = up.cross(u);
      const int objects = std::max(r.objects, 1);
      if (r.objects == 0 || rng.Unit() < 0.7f) {
        return r.centre + u * (e * rng.Signed()) + v * (e * rng.Signed());
      }
      const int k = static_cast<int>(rng.Next() % objects);
      // Object k: a box of side e/8 at a fixed spot of the plane.
      const float ox = e * (-0.6f + 1.2f * (k + 0.5f) / objects);
      const float oz = e * 0.3f * ((k % 2) ? 1.0f : -1.0f);
      const float side = e / 8.0f;
      return r.centre + u * (ox + side * rng.Signed()) +
             v * (oz + side * rng.Signed()) + up * (2.0f * side * rng.Unit());
    }
  }
  return r.centre;
}

// Depth of pixel (u, v) of a pinhole image; the pattern decides its shape.
float PatternDepth(const Recipe& r, uint32_t u, uint32_t v,
                   const Eigen::Vector3f& ray, Rng& rng) {
  const float z0 = r.centre.z();
  const float e = r.extent_m;
  switch (r.pattern) {
    case Pattern::kCoincident:  // a wall facing the sensor
      return z0;
    case Pattern::kCollinear:  // a ramp along the rows
      return z0 + e * static_cast<float>(u) / static_cast<float>(r.width);
    case Pattern::kSheet:
    case Pattern::kScene: {
      const Eigen::Vector4f p = ScenePlane(r);
      const float denom = p.head<3>().dot(ray);
      float z = std::abs(denom) > 1e-9f ? -p[3] / denom : z0;
      if (r.pattern == Pattern::kScene && r.objects > 0) {
        // Objects: patches nearer the sensor, one per column band.
        const uint32_t band = u * static_cast<uint32_t>(r.objects) / r.width;
        const uint32_t lo = r.height / 3, hi = 2 * r.height / 3;
        if (v >= lo && v < hi &&
            (u % std::max(1u, r.width / r.objects)) <
                std::max(1u, r.width / (2 * r.objects))) {
          z -= e * (0.05f + 0.02f * static_cast<float>(band));
        }
      }
      return z;
    }
    case Pattern::kRandomBox:  // random depth
      return z0 + e * rng.Unit();
  }
  return z0;
}

void Sprinkle(const Recipe& r, Rng& rng, Point* p) {
  if (r.nonfinite_share <= 0.0f || rng.Unit() >= r.nonfinite_share) return;
  const float values[] = {std::numeric_limits<float>::quiet_NaN(),
                          std::numeric_limits<float>::infinity(),
                          -std::numeric_limits<float>::infinity()};
  const float bad = values[rng.Next() % 3];
  switch (rng.Next() % 4) {
    case 0:
      p->x = bad;
      break;
    case 1:
      p->y = bad;
      break;
    case 2:
      p->z = bad;
      break;
    default:
      p->x = p->y = p->z = bad;
      break;
  }
}

Cloud::Ptr MakeCloud(const Recipe& r) {
  Rng rng(r.seed);
  auto cloud = std::make_shared<Cloud>();
  const size_t n = r.organized ? size_t{r.width} * r.height : r.points;
  cloud->points.resize(n);
  const Eigen::Vector3f dir = rng.Direction();
  const Eigen::Vector3f a = rng.Direction();
  Eigen::Matrix3f frame;
  frame.col(0) = a.unitOrthogonal();
  frame.col(1) = a.cross(frame.col(0));
  frame.col(2) = a;
  const float fx = 525.0f * static_cast<float>(r.width) / 640.0f;
  const float cx = static_cast<float>(r.width) / 2.0f;
  const float cy = static_cast<float>(r.height) / 2.0f;
  for (size_t i = 0; i < n; ++i) {
    Point& p = cloud->points[i];
    if (r.pinhole) {
      const uint32_t u = static_cast<uint32_t>(i % r.width);
      const uint32_t v = static_cast<uint32_t>(i / r.width);
      const Eigen::Vector3f ray((u - cx) / fx, (v - cy) / fx, 1.0f);
      const float z = PatternDepth(r, u, v, ray, rng);
      if (z > 0.0f && std::isfinite(z)) {
        p.getVector3fMap() = ray * z;
      } else {
        p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
      }
    } else {
      p.getVector3fMap() = PatternPoint(r, i, n, rng, dir, frame);
    }
    Sprinkle(r, rng, &p);
    if (r.colourless) {
      p.r = p.g = p.b = 0;
    } else {
      const uint64_t c = rng.Next();
      p.r = static_cast<uint8_t>(c);
      p.g = static_cast<uint8_t>(c >> 8);
      p.b = static_cast<uint8_t>(c >> 16);
    }
  }
  cloud->width = r.organized ? r.width : static_cast<uint32_t>(n);
  cloud->height = r.organized ? r.height : 1;
  cloud->is_dense = false;
  return cloud;
}

bool Finite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

void CheckDescriptor(const mugshot::ViewDescriptor& d) {
  FUZZ_CHECK(d.vfh.size() == static_cast<size_t>(mugshot::kVfhBins));
  double sum = 0;
  for (float v : d.vfh) {
    FUZZ_CHECK(std::isfinite(v) && v >= 0.0f);
    sum += v;
  }
  FUZZ_CHECK(std::abs(sum - 1.0) < 1e-3);
  for (float v : d.color) FUZZ_CHECK(std::isfinite(v) && v >= 0.0f);
  FUZZ_CHECK(std::isfinite(d.geometry.height_m) &&
             std::isfinite(d.geometry.major_m) &&
             std::isfinite(d.geometry.minor_m));
  FUZZ_CHECK(d.geometry.major_m >= d.geometry.minor_m);
  FUZZ_CHECK(std::isfinite(d.range_m));
  FUZZ_CHECK(d.num_points >= mugshot::kMinClusterPoints);
}

// Indices into `cloud`, in range and naming finite points.
void CheckIndices(const Cloud& cloud, const std::vector<int>& indices,
                  bool ascending) {
  for (size_t i = 0; i < indices.size(); ++i) {
    FUZZ_CHECK(indices[i] >= 0 &&
               static_cast<size_t>(indices[i]) < cloud.size());
    FUZZ_CHECK(Finite(cloud[indices[i]]));
    if (ascending && i > 0) FUZZ_CHECK(indices[i - 1] < indices[i]);
  }
}

void CheckRecognition(const mugshot::Recognition& rec) {
  FUZZ_CHECK(!rec.label.empty());
  FUZZ_CHECK(rec.confidence >= 0.0f && rec.confidence <= 1.0f);
}

// Two box-shaped objects of different sizes, two views each, standing on
// the scene plane at 1 m: enough for RecognizeScene to classify against
// (thresholds and all) at a cost of milliseconds.
const mugshot::ModelSet& Models() {
  static const mugshot::ModelSet* models = [] {
    auto* set = new mugshot::ModelSet;
    Recipe r;
    r.centre = Eigen::Vector3f(0.0f, 0.1f, 1.0f);
    const Eigen::Vector4f plane = ScenePlane(r);
    const Eigen::Vector3f up = plane.head<3>();
    const Eigen::Vector3f u = up.unitOrthogonal();
    const Eigen::Vector3f v = up.cross(u);
    int64_t id = 1;
    for (const float side : {0.06f, 0.12f}) {
      for (uint32_t seed = 1; seed <= 2; ++seed) {
        Rng rng(seed);
        Cloud box;
        for (int i = 0; i < 3000; ++i) {
          Point p;
          // The top and the sensor-facing side of a cube of `side`.
          const float a = rng.Signed() * side / 2, b = rng.Signed() * side / 2;
          const Eigen::Vector3f q = (i % 2)
                                        ? r.centre + u * a + v * b + up * side
                                        : r.centre + u * a + v * (side / 2) +
                                              up * (side * (b / side + 0.5f));
          p.getVector3fMap() = q;
          p.r = side > 0.1f ? 200 : 40;
          p.g = 80;
          p.b = side > 0.1f ? 40 : 200;
          box.push_back(p);
        }
        auto d = mugshot::ComputeDescriptors(box, plane,
                                             mugshot::DescriptorOptions{});
        if (!d.ok()) {
          mugshot::fuzz::Fail(__FILE__, __LINE__, "model view descriptors");
        }
        mugshot::ModelSet::View view;
        view.id = id++;
        view.object = side > 0.1f ? "big_box" : "small_box";
        view.descriptor = std::move(d).value();
        FUZZ_CHECK(set->Add(std::move(view)).ok());
      }
    }
    return set;
  }();
  return *models;
}

bool Verbose() {
  static const bool verbose = std::getenv("MUGSHOT_FUZZ_VERBOSE") != nullptr;
  return verbose;
}

// The cancellation hook: says "cancelled" from its cancel_after-th call on
// (0 = never), and remembers whether it ever did.
struct Hook {
  unsigned after = 0;
  unsigned calls = 0;
  bool fired = false;
  std::function<bool()> Make() {
    calls = 0;
    fired = false;
    return [this] {
      if (after == 0) return false;
      if (++calls >= after) fired = true;
      return fired;
    };
  }
};

// Runs one stage: times it (verbose), and checks that the code is one of
// `allowed` (kDeadlineExceeded only, and always, when the hook fired).
class Stage {
 public:
  Stage(const char* name, Hook* hook) : name_(name), hook_(hook) {
    t0_ = std::chrono::steady_clock::now();
  }
  // Returns true for OK.
  bool Done(const mugshot::Status& s,
            std::initializer_list<StatusCode> allowed) {
    const double ms = std::chrono::duration<double, std::milli>(
                          std::chrono::steady_clock::now() - t0_)
                          .count();
    if (Verbose()) {
      std::fprintf(stderr, "  %-18s %9.1f ms  %s\n", name_, ms,
                   s.ok() ? "ok" : s.ToString().c_str());
    }
    if (hook_ != nullptr && hook_->fired) {
      FUZZ_CHECK(s.code() == StatusCode::kDeadlineExceeded);
      return false;
    }
    if (s.ok()) return true;
    FUZZ_REJECTED("a core stage");
    bool listed = false;
    for (StatusCode c : allowed) listed = listed || s.code() == c;
    if (!listed) {
      std::fprintf(stderr, "%s: unexpected status %s\n", name_,
                   s.ToString().c_str());
    }
    FUZZ_CHECK(listed);
    return false;
  }

 private:
  const char* name_;
  Hook* hook_;
  std::chrono::steady_clock::time_point t0_;
};

void RunDescriptors(const Cloud& cloud,
                    const std::optional<Eigen::Vector4f>& plane) {
  Stage stage("ComputeDescriptors", nullptr);
  auto d =
      mugshot::ComputeDescriptors(cloud, plane, mugshot::DescriptorOptions{});
  if (stage.Done(d.status(), {StatusCode::kInvalidArgument})) {
    CheckDescriptor(*d);
  }
}

void RunDropBackground(const Cloud& cloud) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<int> kept;
  const Cloud::Ptr out =
      mugshot::DropBackground(cloud, mugshot::SegmentationOptions{}, &kept);
  if (Verbose()) {
    std::fprintf(stderr, "  %-18s %9.1f ms  %zu of %zu points\n",
                 "DropBackground",
                 std::chrono::duration<double, std::milli>(
                     std::chrono::steady_clock::now() - t0)
                     .count(),
                 kept.size(), cloud.size());
  }
  FUZZ_CHECK(out != nullptr);
  FUZZ_CHECK(out->size() == kept.size());
  CheckIndices(cloud, kept, /*ascending=*/true);
  for (size_t i = 0; i < kept.size(); ++i) {
    const Point& a = (*out)[i];
    const Point& b = cloud[kept[i]];
    FUZZ_CHECK(a.x == b.x && a.y == b.y && a.z == b.z);
  }
}

void RunSegmentScene(const Cloud& cloud, const Recipe& r, Hook* hook) {
  mugshot::SegmentationOptions options;
  options.threads = r.threads;
  options.cancelled = hook->Make();
  Stage stage("SegmentScene", hook);
  auto seg = mugshot::SegmentScene(cloud, options);
  if (!stage.Done(seg.status(),
                  {StatusCode::kInvalidArgument, StatusCode::kNotFound})) {
    return;
  }
  const Eigen::Vector4f& p = seg->plane.coefficients;
  FUZZ_CHECK(p.allFinite());
  FUZZ_CHECK(std::abs(p.head<3>().norm() - 1.0f) < 1e-3f);
  FUZZ_CHECK(p[3] >= 0.0f);
  for (size_t i = 0; i < seg->objects.size(); ++i) {
    const auto& o = seg->objects[i];
    FUZZ_CHECK(o.cloud != nullptr);
    FUZZ_CHECK(o.cloud->size() == o.indices.size());
    CheckIndices(cloud, o.indices, /*ascending=*/false);
    if (i > 0) {
      FUZZ_CHECK(seg->objects[i - 1].indices.size() >= o.indices.size());
    }
  }
}

void RunRecognizeScene(const Cloud& cloud, const Recipe& r, Hook* hook) {
  mugshot::PipelineOptions options;
  options.threads = r.threads;
  options.cancelled = hook->Make();
  Stage stage("RecognizeScene", hook);
  auto res = mugshot::RecognizeScene(cloud, Models(), options);
  if (!stage.Done(res.status(),
                  {StatusCode::kInvalidArgument, StatusCode::kNotFound})) {
    return;
  }
  FUZZ_CHECK(options.max_objects == 0 ||
             res->objects.size() <= static_cast<size_t>(options.max_objects));
  for (const auto& o : res->objects) {
    CheckRecognition(o.recognition);
    CheckDescriptor(o.descriptor);
    CheckIndices(cloud, o.indices, /*ascending=*/false);
  }
}

void RunRecognizeCluster(const Cloud& cloud,
                         const std::optional<Eigen::Vector4f>& plane,
                         const Recipe& r, Hook* hook) {
  mugshot::PipelineOptions options;
  options.threads = r.threads;
  options.cancelled = hook->Make();
  Stage stage("RecognizeCluster", hook);
  auto res = mugshot::RecognizeCluster(cloud, plane, Models(), options);
  if (!stage.Done(res.status(), {StatusCode::kInvalidArgument})) return;
  FUZZ_CHECK(res->objects.size() == 1);
  CheckRecognition(res->objects[0].recognition);
  CheckDescriptor(res->objects[0].descriptor);
  CheckIndices(cloud, res->objects[0].indices, /*ascending=*/true);
}

const char* PatternName(Pattern p) {
  switch (p) {
    case Pattern::kCoincident:
      return "coincident";
    case Pattern::kCollinear:
      return "collinear";
    case Pattern::kSheet:
      return "sheet";
    case Pattern::kRandomBox:
      return "random-box";
    case Pattern::kScene:
      return "plane+objects";
  }
  return "?";
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // RANSAC on a degenerate cloud prints a line per rejected sample.
  static const bool quiet = [] {
    if (!Verbose()) pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
    return true;
  }();
  (void)quiet;
  (void)Models();  // built once, outside the first input's time
  const Recipe r = Decode(data, size);
  const Cloud::Ptr cloud = MakeCloud(r);
  std::optional<Eigen::Vector4f> plane;
  if (r.plane_mode == 1) plane = ScenePlane(r);
  if (r.plane_mode == 2) plane = r.plane;
  if (Verbose()) {
    std::fprintf(stderr,
                 "recipe: %s, %ux%u%s, extent %g m, centre (%g, %g, %g), "
                 "non-finite %.2f, seed %u, stages 0x%x, cancel after %u, "
                 "%d objects, %d threads, plane mode %d\n",
                 PatternName(r.pattern), cloud->width, cloud->height,
                 r.pinhole ? " pinhole" : "", r.extent_m, r.centre.x(),
                 r.centre.y(), r.centre.z(), r.nonfinite_share, r.seed,
                 r.stages, r.cancel_after, r.objects, r.threads, r.plane_mode);
  }
  Hook hook;
  hook.after = r.cancel_after;
  if (r.stages & 1) RunDescriptors(*cloud, plane);
  if (r.stages & 2) RunDropBackground(*cloud);
  if (r.stages & 4) RunSegmentScene(*cloud, r, &hook);
  if (r.stages & 8) RunRecognizeScene(*cloud, r, &hook);
  if (r.stages & 16) RunRecognizeCluster(*cloud, plane, r, &hook);
  return 0;
}
