// Reading the CLI's inputs (input.h), with the guards that check a PCD or
// PLY header before PCL reads the file and the blob before it is converted.
#include "input.h"

#include "crop_input.h"

#include <pcl/PCLPointCloud2.h>
#include <pcl/common/io.h>
#include <pcl/console/print.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <exception>
#include <sstream>
#include <string>
#include <vector>

#include "image_io.h"

namespace mugshot::cli {
namespace {

std::string LowerExtension(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash))
    return "";
  std::string e = path.substr(dot + 1);
  std::transform(e.begin(), e.end(), e.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return e;
}

Status CheckReadable(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return InvalidArgumentError(std::strerror(errno));
  std::fclose(f);
  return OkStatus();
}

bool HasField(const pcl::PCLPointCloud2& c, const char* name) {
  return std::any_of(c.fields.begin(), c.fields.end(),
                     [&](const pcl::PCLPointField& f) { return f.name == name; });
}

// --- Hostile-file guards (tests/fuzz, docs/RELIABILITY.md "Fuzzing") -------
// PCL 1.13's readers trust their headers: a PCD header without FIELDS (even
// an empty file) dereferences null in PCDReader::read (PCL issue #5854), a
// tiny file may declare billions of points and make the reader or
// fromPCLPointCloud2 allocate them, and a PLY camera element's viewport sets
// width x height independently of the vertices read, so the conversion
// reads past the data. PCL's PLY reader also lays a vertex out from its
// property names (uchar red/green/blue/alpha pack into one rgb field,
// obj_info num_cols/num_rows size the cloud) and only asserts when the
// layout and the bytes written disagree. The header is therefore checked
// before PCL sees the file and the blob before it is converted.

// More than a 4096x3072 frame (wire::Limits::max_pixels) is never sent.
constexpr uint64_t kMaxFilePoints = 4096ull * 3072ull;
constexpr uint64_t kMaxFileBytes = 1ull << 30;  // decoded body
constexpr size_t kMaxHeaderBytes = 64 * 1024;

// boost::split(..., is_any_of(seps), token_compress_on), as PCL calls it: a
// line that starts with a separator gives an empty first token.
std::vector<std::string> SplitCompressed(const std::string& line,
                                         const char* seps) {
  std::vector<std::string> t;
  size_t pos = 0;
  while (pos <= line.size()) {
    const size_t end = std::min(line.find_first_of(seps, pos), line.size());
    t.push_back(line.substr(pos, end - pos));
    pos = line.find_first_not_of(seps, end);
    if (pos == std::string::npos) break;
  }
  return t;
}

// Splits like PCL's readers: PCD on runs of ' ', '\t', '\r', PLY on any
// whitespace (istream >>).
std::vector<std::string> Tokens(const std::string& line, bool pcd) {
  if (pcd) return SplitCompressed(line, " \t\r");
  std::vector<std::string> t;
  std::istringstream in(line);
  for (std::string w; in >> w;) t.push_back(w);
  return t;
}

bool ParseCount(const std::string& s, uint64_t* v) {
  if (s.empty() || s.size() > 19 ||
      !std::all_of(s.begin(), s.end(),
                   [](unsigned char c) { return std::isdigit(c); })) {
    return false;
  }
  *v = std::stoull(s);
  return true;
}

// The first kMaxHeaderBytes of the file (all of a shorter one) and its size.
std::string ReadPrefix(const std::string& path, uint64_t* file_size) {
  std::string head;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return head;
  head.resize(kMaxHeaderBytes);
  head.resize(std::fread(head.data(), 1, head.size(), f));
  std::fseek(f, 0, SEEK_END);
  const long end = std::ftell(f);
  *file_size = end < 0 ? 0 : static_cast<uint64_t>(end);
  std::fclose(f);
  return head;
}

// Splits the header into tokenized lines up to and including the one whose
// keyword is `last`; *body is the offset of the first byte after it. Any
// line that is not a comment or one of `keys` is refused: PCL's PCD reader
// silently ends the header at such a line (and then crashes on the missing
// FIELDS), and its PLY parser misreads the elements around it. raw, if
// given, receives every header line (comments too) untokenized, without its
// '\n'.
bool HeaderLines(const std::string& head, const std::string& last,
                 const std::vector<std::string>& keys, bool pcd,
                 std::vector<std::vector<std::string>>* lines, size_t* body,
                 std::vector<std::string>* raw = nullptr) {
  size_t pos = 0;
  while (pos < head.size()) {
    const size_t nl = head.find('\n', pos);
    if (nl == std::string::npos) return false;
    std::string line = head.substr(pos, nl - pos);
    pos = nl + 1;
    if (line.find('\0') != std::string::npos) return false;
    if (raw != nullptr) raw->push_back(line);
    std::vector<std::string> t = Tokens(line, pcd);
    if (t.empty() || t[0].empty()) return false;
    if (pcd ? t[0][0] == '#' : t[0] == "comment") continue;
    if (std::find(keys.begin(), keys.end(), t[0]) == keys.end()) return false;
    lines->push_back(t);
    if (t[0] == last) {
      *body = pos;
      return true;
    }
  }
  return false;
}

// PCL keeps parsing header keywords after DATA (until a line it does not
// know), so a body that starts like "COLUMNS..." empties the fields and
// crashes the reader. Refuses a body whose first non-empty, non-comment
// line PCL would take for a header line (its keywords match by prefix).
// head: the file's prefix (ReadPrefix), body: the offset after DATA.
Status CheckPcdBodyStart(const std::string& head, size_t body) {
  for (size_t pos = body;;) {
    if (pos >= head.size()) {
      if (head.size() == kMaxHeaderBytes) {
        return InvalidArgumentError("PCD file: cannot find the body");
      }
      break;
    }
    size_t nl = head.find('\n', pos);
    if (nl == std::string::npos) nl = head.size();
    std::string line = head.substr(pos, nl - pos);
    pos = nl + 1;
    const size_t a = line.find_first_not_of(" \t\r\n\v\f");
    if (a == std::string::npos) {
      if (line.empty()) continue;
      break;  // only whitespace: PCL stops here
    }
    line = line.substr(a);
    if (line[0] == '#') continue;
    bool keyword = false;
    for (const char* k : {"VERSION", "FIELDS", "COLUMNS", "SIZE", "TYPE",
                          "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS",
                          "DATA"}) {
      keyword = keyword || line.compare(0, std::strlen(k), k) == 0;
    }
    if (keyword) {
      return InvalidArgumentError(
          "PCD file: the data starts with a header keyword");
    }
    break;
  }
  return OkStatus();
}

// The values of a PCD header's lines, as CheckPcdHeader checks them.
struct PcdHeader {
  std::vector<uint64_t> sizes, counts;         // SIZE and COUNT, per field
  std::vector<std::string> types;              // TYPE, per field
  size_t fields = 0;                           // FIELDS (or COLUMNS) count
  uint64_t width = 0, height = 1, points = 0;  // WIDTH, HEIGHT, POINTS
  bool have_width = false, have_points = false;  // WIDTH, POINTS given
  std::string data;  // DATA: ascii, binary or binary_compressed
};

// Reads the tokenized header lines into *h; refuses a SIZE or COUNT value
// outside 1-65535 and a WIDTH, HEIGHT or POINTS that is not one count.
Status ReadPcdHeader(const std::vector<std::vector<std::string>>& lines,
                     PcdHeader* h) {
  std::vector<uint64_t>& sizes = h->sizes;
  std::vector<uint64_t>& counts = h->counts;
  std::vector<std::string>& types = h->types;
  size_t& fields = h->fields;
  uint64_t &width = h->width, &height = h->height, &points = h->points;
  bool &have_width = h->have_width, &have_points = h->have_points;
  std::string& data = h->data;
  for (const auto& t : lines) {
    const std::string& key = t[0];
    if (key == "FIELDS" || key == "COLUMNS") {
      fields = t.size() - 1;
    } else if (key == "SIZE" || key == "COUNT") {
      auto& out = key == "SIZE" ? sizes : counts;
      for (size_t i = 1; i < t.size(); ++i) {
        uint64_t v = 0;
        if (!ParseCount(t[i], &v) || v == 0 || v > 65535) {
          return InvalidArgumentError("PCD header: bad " + key + " value");
        }
        out.push_back(v);
      }
    } else if (key == "TYPE") {
      types.assign(t.begin() + 1, t.end());
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      uint64_t v = 0;
      if (t.size() != 2 || !ParseCount(t[1], &v)) {
        return InvalidArgumentError("PCD header: bad " + key);
      }
      if (key == "WIDTH") width = v, have_width = true;
      if (key == "HEIGHT") height = v;
      if (key == "POINTS") points = v, have_points = true;
    } else if (key == "DATA") {
      data = t.size() == 2 ? t[1] : "";
    }
  }
  return OkStatus();
}

Status CheckPcdHeader(const std::string& path) {
  uint64_t file_size = 0;
  const std::string head = ReadPrefix(path, &file_size);
  std::vector<std::vector<std::string>> lines;
  size_t body = 0;
  static const std::vector<std::string> kKeys = {
      "VERSION", "FIELDS", "COLUMNS", "SIZE",   "TYPE",
      "COUNT",   "WIDTH",  "HEIGHT",  "VIEWPOINT", "POINTS", "DATA"};
  if (!HeaderLines(head, "DATA", kKeys, /*pcd=*/true, &lines, &body)) {
    return InvalidArgumentError(
        "not a PCD file (header has an unknown line or no DATA line)");
  }
  // PCL keeps parsing header keywords after DATA (until a line it does not
  // know), so a body that starts like "COLUMNS..." empties the fields and
  // crashes the reader.
  if (Status st = CheckPcdBodyStart(head, body); !st.ok()) return st;
  PcdHeader hdr;
  if (Status st = ReadPcdHeader(lines, &hdr); !st.ok()) return st;
  const std::vector<uint64_t>& sizes = hdr.sizes;
  const std::vector<uint64_t>& counts = hdr.counts;
  const std::vector<std::string>& types = hdr.types;
  const size_t fields = hdr.fields;
  const uint64_t width = hdr.width, height = hdr.height, points = hdr.points;
  const bool have_width = hdr.have_width, have_points = hdr.have_points;
  const std::string& data = hdr.data;
  if (fields == 0) return InvalidArgumentError("PCD header: no FIELDS");
  if (sizes.size() != fields || (!counts.empty() && counts.size() != fields)) {
    return InvalidArgumentError("PCD header: SIZE/COUNT do not match FIELDS");
  }
  // PCL lays fields out by SIZE but writes ASCII values by TYPE; a
  // mismatch (or a missing TYPE) writes past each point.
  if (types.size() != fields) {
    return InvalidArgumentError("PCD header: TYPE does not match FIELDS");
  }
  for (size_t i = 0; i < fields; ++i) {
    const uint64_t z = sizes[i];
    const bool ok = types[i] == "F" ? (z == 4 || z == 8)
                    : (types[i] == "I" || types[i] == "U")
                        ? (z == 1 || z == 2 || z == 4 || z == 8)
                        : false;
    if (!ok) {
      return InvalidArgumentError("PCD header: TYPE " + types[i] +
                                  " with SIZE " + std::to_string(z));
    }
  }
  if (!have_width) return InvalidArgumentError("PCD header: no WIDTH");
  if (width > kMaxFilePoints || height > kMaxFilePoints ||
      width * height > kMaxFilePoints) {
    return InvalidArgumentError("PCD header: more than " +
                                std::to_string(kMaxFilePoints) + " points");
  }
  if (have_points && points != width * height) {
    return InvalidArgumentError("PCD header: POINTS is not WIDTH x HEIGHT");
  }
  const uint64_t n = width * height;
  uint64_t step = 0, values = 0;
  for (size_t i = 0; i < fields; ++i) {
    const uint64_t c = counts.empty() ? 1 : counts[i];
    step += sizes[i] * c;
    values += c;
  }
  if (step > (1u << 20) || n * step > kMaxFileBytes) {
    return InvalidArgumentError("PCD header: declared data is too large");
  }
  const uint64_t have = file_size > body ? file_size - body : 0;
  if (data == "ascii") {
    // At least one character and one separator per value.
    if (n != 0 && 2 * n * values - 1 > have) {
      return InvalidArgumentError("PCD file is shorter than its header says");
    }
  } else if (data == "binary") {
    if (n * step > have) {
      return InvalidArgumentError("PCD file is shorter than its header says");
    }
  } else if (data == "binary_compressed") {
    // PCL allocates the body's declared raw size before it compares it with
    // the header's points, so the sizes are checked whenever a body is
    // there, even for a header of no points (HEIGHT 0 with a 4 GB "raw"
    // size would allocate 4 GB).
    const bool sized = have >= 8 && head.size() >= body + 8;
    if (!sized && n != 0) {
      return InvalidArgumentError("PCD file: compressed body truncated");
    }
    if (sized) {
      uint32_t compressed = 0, raw = 0;
      std::memcpy(&compressed, head.data() + body, 4);
      std::memcpy(&raw, head.data() + body + 4, 4);
      // LZF expands at most ~88:1 (264 bytes per 3-byte back-reference).
      if (compressed > have - 8 || raw != n * step ||
          raw > 100ull * compressed + 1024) {
        return InvalidArgumentError(
            "PCD file: compressed body does not match its header");
      }
    }
  } else {
    return InvalidArgumentError("PCD header: unknown DATA type");
  }
  return OkStatus();
}

int PlyTypeSize(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "int32" || t == "uint32" ||
      t == "float" || t == "float32") {
    return 4;
  }
  if (t == "double" || t == "float64") return 8;
  return 0;
}

// The raw lines: PCL's obj_info handler splits them itself, on runs of
// ' ' and '\t' (boost::split), reads the values with atoi, and asserts
// that the first token is "obj_info", which fails on an indented line.
// Sets *cols and *rows from obj_info num_cols / num_rows (left as they are
// when not given).
Status ReadPlyObjInfo(const std::vector<std::string>& raw, uint64_t* cols_out,
                      uint64_t* rows_out) {
  uint64_t& cols = *cols_out;
  uint64_t& rows = *rows_out;
  for (std::string line : raw) {
    if (!line.empty() && line.back() == '\r') {
      line.pop_back();  // atoi stops there
    }
    if (line.empty() || line[0] == ' ' || line[0] == '\t' || line[0] == '\r' ||
        line[0] == '\v' || line[0] == '\f') {
      return InvalidArgumentError("PLY header: a line starts with whitespace");
    }
    const std::vector<std::string> st = SplitCompressed(line, " \t");
    if (st[0] != "obj_info" || st.size() < 3 ||
        (st[1] != "num_cols" && st[1] != "num_rows")) {
      continue;
    }
    uint64_t v = 0;
    if (!ParseCount(st[2], &v) || v == 0 || v > kMaxFilePoints) {
      return InvalidArgumentError("PLY header: bad obj_info " + st[1]);
    }
    (st[1] == "num_cols" ? cols : rows) = v;
  }
  return OkStatus();
}

// PCL's colour handling of uchar vertex properties: red appends the rgb
// field, blue writes it and moves on, alpha renames it to rgba. Anything
// but red, green, blue[, alpha] in that order writes past a point. The
// enumerators are in that order: the check below relies on it.
enum class PlyColour { kNone, kRed, kGreen, kBlue, kAlpha };

// Steps *colour by one vertex property line t (list: a list property):
// refuses a colour property out of the order above.
Status NextPlyColour(const std::vector<std::string>& t, bool list,
                     PlyColour* colour_io) {
  PlyColour& colour = *colour_io;
  // Any other property may not come between red and blue; each colour
  // property must follow the one before it in the enum.
  const std::string& n = t.back();
  PlyColour next = PlyColour::kNone;
  if (!list && (t[1] == "uchar" || t[1] == "uint8")) {
    if (n == "red" || n == "diffuse_red") next = PlyColour::kRed;
    if (n == "green" || n == "diffuse_green") next = PlyColour::kGreen;
    if (n == "blue" || n == "diffuse_blue") next = PlyColour::kBlue;
    if (n == "alpha") next = PlyColour::kAlpha;
  }
  const bool in_order =
      next == PlyColour::kNone
          ? colour != PlyColour::kRed && colour != PlyColour::kGreen
          : static_cast<int>(colour) == static_cast<int>(next) - 1;
  if (!in_order) {
    return InvalidArgumentError(
        "PLY header: vertex colour must be uchar red, green, blue "
        "[, alpha] in that order, once ('" +
        n + "' is out of place)");
  }
  if (next != PlyColour::kNone) colour = next;
  return OkStatus();
}

Status CheckPlyHeader(const std::string& path) {
  uint64_t file_size = 0;
  const std::string head = ReadPrefix(path, &file_size);
  std::vector<std::vector<std::string>> lines;
  std::vector<std::string> raw;
  size_t body = 0;
  if (head.compare(0, 4, "ply\n") != 0 && head.compare(0, 5, "ply\r\n") != 0) {
    return InvalidArgumentError("not a PLY file (no 'ply' magic)");
  }
  static const std::vector<std::string> kKeys = {
      "ply", "format", "element", "property", "obj_info", "end_header"};
  if (!HeaderLines(head, "end_header", kKeys, /*pcd=*/false, &lines, &body,
                   &raw)) {
    return InvalidArgumentError(
        "not a PLY file (header has an unknown line or no end_header)");
  }
  for (size_t i = 1; i < lines.size(); ++i) {
    if (lines[i][0] == "ply") return InvalidArgumentError("PLY header: bad line");
  }
  uint64_t cols = 0, rows = 0;  // obj_info num_cols / num_rows; 0 = not given
  if (Status st = ReadPlyObjInfo(raw, &cols, &rows); !st.ok()) return st;
  bool ascii = false, have_format = false;
  uint64_t need = 0, count = 0, record = 0;
  bool in_element = false, vertex = false;
  int vertex_elements = 0;
  uint64_t vertex_count = 0;
  PlyColour colour = PlyColour::kNone;
  auto close_element = [&]() -> bool {
    if (in_element) {
      if (record != 0 && count > (kMaxFileBytes * 8) / record) return false;
      need += count * record;
    }
    return need <= kMaxFileBytes * 8;
  };
  for (const auto& t : lines) {
    const std::string& key = t[0];
    if (key == "format") {
      if (t.size() != 3 || t[2] != "1.0" ||
          (t[1] != "ascii" && t[1] != "binary_little_endian" &&
           t[1] != "binary_big_endian")) {
        return InvalidArgumentError("PLY header: bad format line");
      }
      ascii = t[1] == "ascii";
      have_format = true;
    } else if (key == "element") {
      if (!close_element()) {
        return InvalidArgumentError("PLY header: declared data is too large");
      }
      if (t.size() != 3 || !ParseCount(t[2], &count) ||
          count > kMaxFilePoints) {
        return InvalidArgumentError("PLY header: bad element count");
      }
      in_element = true;
      vertex = t[1] == "vertex";
      record = 0;
      if (vertex) {
        if (++vertex_elements > 1) {
          return InvalidArgumentError(
              "PLY header: more than one vertex element");
        }
        vertex_count = count;
      }
    } else if (key == "property") {
      if (!in_element) {
        return InvalidArgumentError("PLY header: property before element");
      }
      const bool list = t.size() == 5 && t[1] == "list";
      if (!list && t.size() != 3) {
        return InvalidArgumentError("PLY header: bad property");
      }
      // PCL 1.13 asserts (aborts) on some list properties of vertices; a
      // point cloud has none.
      if (list && vertex) {
        return InvalidArgumentError("PLY header: list property on vertices");
      }
      const int size = PlyTypeSize(t[list ? 2 : 1]);
      if (size == 0 || (list && PlyTypeSize(t[3]) == 0)) {
        return InvalidArgumentError("PLY header: unknown property type");
      }
      if (vertex) {
        if (Status st = NextPlyColour(t, list, &colour); !st.ok()) return st;
      }
      // ASCII: a digit and a separator; binary: the scalar or list count.
      record += ascii ? 2 : static_cast<uint64_t>(size);
    }
  }
  if (!have_format) return InvalidArgumentError("PLY header: no format");
  if (colour == PlyColour::kRed || colour == PlyColour::kGreen) {
    return InvalidArgumentError("PLY header: vertex colour has no blue");
  }
  // PCL sizes the cloud by num_cols x num_rows when both are given (one
  // alone replaces the width but not the height): fewer cells than vertices
  // writes past the cloud, more is a grid with holes.
  if ((cols != 0) != (rows != 0)) {
    return InvalidArgumentError(
        "PLY header: obj_info num_cols and num_rows come together");
  }
  if (cols != 0 &&
      (cols * rows > kMaxFilePoints || cols * rows < vertex_count)) {
    return InvalidArgumentError("PLY header: obj_info num_cols x num_rows (" +
                                std::to_string(cols) + "x" +
                                std::to_string(rows) + ") does not hold the " +
                                std::to_string(vertex_count) + " vertices");
  }
  if (!close_element()) {
    return InvalidArgumentError("PLY header: declared data is too large");
  }
  const uint64_t have = file_size > body ? file_size - body : 0;
  if (need > have + 1) {
    return InvalidArgumentError("PLY file is shorter than its header says");
  }
  return OkStatus();
}

// The loaded blob must hold width x height points of point_step bytes and
// every field must lie inside a point, or fromPCLPointCloud2 reads past the
// data (a PLY camera element's viewport sets width/height on its own).
Status CheckBlob(const pcl::PCLPointCloud2& c) {
  const uint64_t n = uint64_t{c.width} * c.height;
  if (n > kMaxFilePoints) {
    return InvalidArgumentError("more than " + std::to_string(kMaxFilePoints) +
                                " points");
  }
  if (c.point_step == 0) return InvalidArgumentError("points have no fields");
  for (const auto& f : c.fields) {
    const int size = pcl::getFieldSize(f.datatype);
    if (size == 0 ||
        uint64_t{f.offset} + uint64_t(size) * std::max<uint32_t>(f.count, 1) >
            c.point_step) {
      return InvalidArgumentError("field '" + f.name + "' lies outside a point");
    }
  }
  if (c.height > 0 && (uint64_t{c.row_step} < uint64_t{c.width} * c.point_step ||
                       c.data.size() < uint64_t{c.row_step} * c.height)) {
    return InvalidArgumentError(
        "the file holds fewer points than its width x height (" +
        std::to_string(c.width) + "x" + std::to_string(c.height) + ")");
  }
  return OkStatus();
}

}  // namespace

bool IsCloudFile(const std::string& path) {
  const std::string e = LowerExtension(path);
  return e == "pcd" || e == "ply" || IsCropFile(path);
}

StatusOr<client::CloudInput> LoadCloudFile(
    const std::string& path, const client::PclAdapterOptions& options) {
  MUGSHOT_RETURN_IF_ERROR(CheckReadable(path));
  // PCL's console would only repeat our messages less clearly (and its
  // RANSAC warns of every degenerate sample the crop's plane fit draws).
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  if (IsCropFile(path)) {
    return LoadCropView(path, kCropDatasetIntrinsics, options);
  }
  const std::string ext = LowerExtension(path);
  if (ext != "pcd" && ext != "ply") {
    return InvalidArgumentError("not a .pcd, .ply or <view>_crop.png file");
  }
  // Our own messages name the file and the reason.
  MUGSHOT_RETURN_IF_ERROR(ext == "pcd" ? CheckPcdHeader(path)
                                       : CheckPlyHeader(path));
  pcl::PCLPointCloud2 blob;
  pcl::PointCloud<pcl::PointXYZRGB> cloud;
  try {
    const int rc = ext == "pcd" ? pcl::io::loadPCDFile(path, blob)
                                : pcl::io::loadPLYFile(path, blob);
    if (rc < 0) return InvalidArgumentError("not a valid ." + ext + " file");
    if (uint64_t{blob.width} * blob.height == 0) {
      return InvalidArgumentError("cloud has no points");
    }
    MUGSHOT_RETURN_IF_ERROR(CheckBlob(blob));
    if (!HasField(blob, "x") || !HasField(blob, "y") || !HasField(blob, "z")) {
      std::string fields;
      for (const auto& f : blob.fields) fields += (fields.empty() ? "" : " ") + f.name;
      return Status(StatusCode::kFailedPrecondition,
                    "not a cloud of points: no x y z fields (has: " + fields +
                        ")");
    }
    const bool has_color = HasField(blob, "rgb") || HasField(blob, "rgba");
    pcl::fromPCLPointCloud2(blob, cloud);
    if (!has_color) {
      // fromPCLPointCloud2 leaves unmapped fields at zero: black, not grey.
      for (auto& p : cloud.points) p.r = p.g = p.b = 128;
    }
  } catch (const std::exception& e) {
    return InvalidArgumentError(std::string("cannot parse: ") + e.what());
  }
  if (cloud.empty()) return InvalidArgumentError("cloud has no points");
  return client::CloudInputFromPcl(cloud, options);
}

StatusOr<client::CloudInput> LoadRgbdPair(
    const std::string& depth_path, const std::string& color_path,
    const wire::Intrinsics& intrinsics,
    const client::PclAdapterOptions& options) {
  StatusOr<wire::DepthImage> depth = ReadDepthImage(depth_path);
  if (!depth.ok()) {
    return InvalidArgumentError(depth_path + ": " + depth.status().message());
  }
  client::RgbdInput f;
  f.depth = std::move(*depth);
  if (!color_path.empty()) {
    StatusOr<wire::ColorImage> color = ReadColorImage(color_path);
    if (!color.ok()) {
      return InvalidArgumentError(color_path + ": " +
                                  color.status().message());
    }
    if (color->width != f.depth.width || color->height != f.depth.height) {
      return InvalidArgumentError(
          color_path + ": colour is " + std::to_string(color->width) + "x" +
          std::to_string(color->height) + " but depth is " +
          std::to_string(f.depth.width) + "x" + std::to_string(f.depth.height));
    }
    f.color = std::move(*color);
  }
  f.intrinsics = intrinsics;
  f.depth_unit_m = options.depth_unit_m;
  f.depth_encoding = options.depth_encoding;
  f.color_encoding =
      color_path.empty() ? client::ColorEncoding::kNone : options.color_encoding;
  f.jpeg_quality = options.jpeg_quality;
  client::CloudInput in;
  in.data = std::move(f);
  in.kind = options.kind == client::CloudKind::kAuto ? client::CloudKind::kScene
                                                     : options.kind;
  return in;
}

std::optional<wire::Intrinsics> ParseIntrinsics(const std::string& s) {
  std::istringstream in(s);
  float v[4];
  char comma = 0;
  for (int i = 0; i < 4; ++i) {
    if (!(in >> v[i])) return std::nullopt;
    if (i < 3 && (!(in >> comma) || comma != ',')) return std::nullopt;
  }
  if (!(in >> std::ws).eof()) return std::nullopt;
  for (float x : v) if (!std::isfinite(x)) return std::nullopt;
  if (v[0] <= 0 || v[1] <= 0) return std::nullopt;
  return wire::Intrinsics{v[0], v[1], v[2], v[3]};
}

}  // namespace mugshot::cli
