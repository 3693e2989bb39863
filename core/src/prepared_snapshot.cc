// EncodePrepared and DecodePrepared (see prepared_snapshot.h), and the code
// hash a snapshot carries.
#include "prepared_snapshot.h"

#include <cmath>
#include <cstring>
#include <utility>

#include "index_kernels.h"
#include "mugshot/core/metrics.h"

namespace mugshot {
namespace internal {
namespace {

// The layout, host byte order (the magic reads differently in
// the other one): magic, format, code hash (length + bytes), view count,
// has_lists; the lists (nlist, dim, nlist x dim centroid floats in the sqrt
// space, as many raw ones, nlist sizes, id count, ids); calibration count, each
// (metric, stages, k, the nine figures of Calibration).
constexpr uint32_t kPreparedMagic = 0x3150534du;  // "MSP1" little-endian
constexpr uint32_t kPreparedFormat = 1;
// A hash of the code whose results a snapshot holds (every source and header
// of mugshot_core, from core/CMakeLists.txt, which defines
// MUGSHOT_PREPARED_CODE for this file only), plus the kernel path this CPU
// takes (the AVX2 one rounds differently, so its lists differ): a snapshot
// of other code, or of the other path, is refused, never taken for current.
#ifndef MUGSHOT_PREPARED_CODE
#define MUGSHOT_PREPARED_CODE "unversioned"
#endif
std::string PreparedCode() {
  return std::string(MUGSHOT_PREPARED_CODE) +
         (internal::HasAvx2Fma() ? "+avx2" : "+portable");
}

// Appends values' bytes in host order to a buffer it owns until Take.
class ByteWriter {
 public:
  template <typename T>
  void Put(const T& v) {
    const char* p = reinterpret_cast<const char*>(&v);
    out_.append(p, sizeof(T));
  }
  template <typename T>
  void PutArray(const std::vector<T>& v) {
    out_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  std::string Take() { return std::move(out_); }

 private:
  std::string out_;
};

// Bounds-checked reads: every Get fails (and stays failed) past the end.
class ByteReader {
 public:
  explicit ByteReader(std::string_view in) : in_(in) {}
  template <typename T>
  bool Get(T* v) {
    if (!ok_ || in_.size() - pos_ < sizeof(T)) return ok_ = false;
    std::memcpy(v, in_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  template <typename T>
  bool GetArray(std::size_t n, std::vector<T>* v) {
    if (!ok_ || n > (in_.size() - pos_) / sizeof(T)) return ok_ = false;
    v->resize(n);
    std::memcpy(v->data(), in_.data() + pos_, n * sizeof(T));
    pos_ += n * sizeof(T);
    return true;
  }
  bool ok() const { return ok_; }
  bool at_end() const { return pos_ == in_.size(); }

 private:
  std::string_view in_;
  std::size_t pos_ = 0;
  bool ok_ = true;
};

}  // namespace

std::string EncodePrepared(const PreparedSnapshot& snapshot, int dim) {
  ByteWriter w;
  w.Put(kPreparedMagic);
  w.Put(kPreparedFormat);
  const std::string code = PreparedCode();
  w.Put(static_cast<uint32_t>(code.size()));
  w.PutArray(std::vector<char>(code.begin(), code.end()));
  w.Put(snapshot.views);
  const std::optional<VfhIndex::Lists>& lists = snapshot.lists;
  w.Put(static_cast<uint8_t>(lists.has_value()));
  if (lists) {
    w.Put(static_cast<uint32_t>(lists->sizes.size()));
    w.Put(static_cast<uint32_t>(dim));
    w.PutArray(lists->centroids);
    w.PutArray(lists->raw_centroids);
    w.PutArray(lists->sizes);
    w.Put(static_cast<uint64_t>(lists->ids.size()));
    w.PutArray(lists->ids);
  }
  const std::vector<PreparedCalibration>& cals = snapshot.calibrations;
  w.Put(static_cast<uint32_t>(cals.size()));
  for (const PreparedCalibration& p : cals) {
    w.Put(p.metric);
    w.Put(p.stages);
    w.Put(p.k);
    for (double v :
         {p.cal.s_vfh, p.cal.s_geo, p.cal.s_col, p.cal.w_geo, p.cal.w_col,
          p.cal.t_vfh, p.cal.t_geo, p.cal.t_col, p.cal.t_score}) {
      w.Put(v);
    }
  }
  return w.Take();
}

StatusOr<PreparedSnapshot> DecodePrepared(std::string_view bytes) {
  ByteReader r(bytes);
  uint32_t magic = 0, format = 0, code_size = 0;
  if (!r.Get(&magic) || magic != kPreparedMagic) {
    return DataLossError("not a prepared-models snapshot (bad magic)");
  }
  if (!r.Get(&format) || format != kPreparedFormat) {
    return DataLossError("prepared-models snapshot format " +
                         std::to_string(format) + ", this build reads " +
                         std::to_string(kPreparedFormat));
  }
  std::vector<char> code;
  if (!r.Get(&code_size) || !r.GetArray(code_size, &code)) {
    return DataLossError("prepared-models snapshot truncated");
  }
  if (std::string(code.begin(), code.end()) != PreparedCode()) {
    return FailedPreconditionError(
        "prepared-models snapshot written by other classifier code (" +
        std::string(code.begin(), code.end()) + ", this build " +
        PreparedCode() + ")");
  }
  uint64_t views = 0;
  uint8_t has_lists = 0;
  r.Get(&views);
  r.Get(&has_lists);
  std::optional<VfhIndex::Lists> lists;
  if (has_lists) {
    lists.emplace();
    uint32_t nlist = 0, dim = 0;
    uint64_t nids = 0;
    r.Get(&nlist);
    r.Get(&dim);
    r.GetArray(std::size_t(nlist) * dim, &lists->centroids);
    r.GetArray(std::size_t(nlist) * dim, &lists->raw_centroids);
    r.GetArray(nlist, &lists->sizes);
    r.Get(&nids);
    r.GetArray(nids, &lists->ids);
    if (r.ok() && static_cast<int>(dim) != kVfhBins) {
      return InvalidArgumentError("prepared-models snapshot has " +
                                  std::to_string(dim) + "-bin lists, not " +
                                  std::to_string(kVfhBins));
    }
  }
  uint32_t ncal = 0;
  r.Get(&ncal);
  std::vector<PreparedCalibration> cals;
  for (uint32_t i = 0; i < ncal && r.ok(); ++i) {
    PreparedCalibration p;
    r.Get(&p.metric);
    r.Get(&p.stages);
    r.Get(&p.k);
    for (double* v :
         {&p.cal.s_vfh, &p.cal.s_geo, &p.cal.s_col, &p.cal.w_geo, &p.cal.w_col,
          &p.cal.t_vfh, &p.cal.t_geo, &p.cal.t_col, &p.cal.t_score}) {
      r.Get(v);
      if (std::isnan(*v)) {
        return DataLossError("prepared-models snapshot holds NaN");
      }
    }
    // What Calibrate can produce: finite positive scales, weights in [0, 1],
    // non-negative (possibly infinite) thresholds.
    const Calibration& c = p.cal;
    const bool scales = std::isfinite(c.s_vfh) && c.s_vfh > 0.0 &&
                        std::isfinite(c.s_geo) && c.s_geo > 0.0 &&
                        std::isfinite(c.s_col) && c.s_col > 0.0;
    const bool weights =
        c.w_geo >= 0.0 && c.w_geo <= 1.0 && c.w_col >= 0.0 && c.w_col <= 1.0;
    const bool thresholds =
        c.t_vfh >= 0.0 && c.t_geo >= 0.0 && c.t_col >= 0.0 && c.t_score >= 0.0;
    if (r.ok() && !(scales && weights && thresholds)) {
      return DataLossError(
          "prepared-models snapshot has a calibration out of range");
    }
    if (p.metric < 0 || p.metric >= static_cast<int>(kAllMetrics.size()) ||
        p.stages < 0 ||
        p.stages > static_cast<int>(Stages::kVfhGeometryColor) || p.k < 1) {
      return DataLossError(
          "prepared-models snapshot has a calibration for "
          "unknown options");
    }
    cals.push_back(p);
  }
  if (!r.ok()) return DataLossError("prepared-models snapshot truncated");
  if (!r.at_end()) {
    return DataLossError("prepared-models snapshot has trailing bytes");
  }
  PreparedSnapshot snapshot;
  snapshot.views = views;
  snapshot.lists = std::move(lists);
  snapshot.calibrations = std::move(cals);
  return snapshot;
}

}  // namespace internal
}  // namespace mugshot
