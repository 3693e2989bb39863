// PLY and OBJ reading/writing. Hand-written rather than pcl::io so that bad
// files become a Status (PCL's VTK-backed readers print and sometimes abort)
// and so that colour conventions are under our control.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <locale>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "mugshot/sim/mesh.h"

namespace mugshot::sim {
namespace {

// Refuse absurd files before allocating for them.
constexpr uint64_t kMaxFileBytes = uint64_t{4} << 30;
constexpr uint64_t kMaxVertices = 50'000'000;
constexpr uint64_t kMaxPolygonSides = 4096;

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

Status ReadFile(const std::filesystem::path& path, std::string* out) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return NotFoundError("no mesh file " + path.string());
  }
  if (!std::filesystem::is_regular_file(path, ec)) {
    return InvalidArgumentError(path.string() + " is not a regular file");
  }
  const uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) return InternalError("cannot stat " + path.string());
  if (size > kMaxFileBytes) {
    return InvalidArgumentError(path.string() + " is larger than 4 GiB");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return InternalError("cannot open " + path.string());
  out->resize(size);
  if (size > 0 && !in.read(out->data(), static_cast<std::streamsize>(size))) {
    return InternalError("cannot read " + path.string());
  }
  return OkStatus();
}

std::vector<std::string_view> SplitWs(std::string_view line) {
  std::vector<std::string_view> tokens;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    size_t j = i;
    while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
    if (j > i) tokens.push_back(line.substr(i, j - i));
    i = j;
  }
  return tokens;
}

bool ParseDouble(std::string_view s, double* v) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool ParseInt(std::string_view s, int64_t* v) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

// Appends the fan triangulation of `poly` to the mesh.
void AddPolygon(const std::vector<int64_t>& poly, Mesh* mesh,
                const Eigen::Vector3f* color) {
  for (size_t k = 1; k + 1 < poly.size(); ++k) {
    mesh->faces.emplace_back(static_cast<int>(poly[0]),
                             static_cast<int>(poly[k]),
                             static_cast<int>(poly[k + 1]));
    if (color) mesh->face_colors.push_back(*color);
  }
}

// --- PLY ---------------------------------------------------------------------

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParsePlyType(const std::string& s, PlyType* t) {
  if (s == "char" || s == "int8") *t = PlyType::kInt8;
  else if (s == "uchar" || s == "uint8") *t = PlyType::kUint8;
  else if (s == "short" || s == "int16") *t = PlyType::kInt16;
  else if (s == "ushort" || s == "uint16") *t = PlyType::kUint16;
  else if (s == "int" || s == "int32") *t = PlyType::kInt32;
  else if (s == "uint" || s == "uint32") *t = PlyType::kUint32;
  else if (s == "float" || s == "float32") *t = PlyType::kFloat32;
  else if (s == "double" || s == "float64") *t = PlyType::kFloat64;
  else return false;
  return true;
}

size_t PlyTypeSize(PlyType t) {
  switch (t) {
    case PlyType::kInt8: case PlyType::kUint8: return 1;
    case PlyType::kInt16: case PlyType::kUint16: return 2;
    case PlyType::kInt32: case PlyType::kUint32: case PlyType::kFloat32: return 4;
    case PlyType::kFloat64: return 8;
  }
  return 1;
}

// Full scale of an integer colour channel type; 1 for floats.
double PlyColorScale(PlyType t) {
  switch (t) {
    case PlyType::kUint8: case PlyType::kInt8: return 255.0;
    case PlyType::kUint16: case PlyType::kInt16: return 65535.0;
    case PlyType::kFloat32: case PlyType::kFloat64: return 1.0;
    default: return 255.0;
  }
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyFormat { kAscii, kBinaryLe, kBinaryBe };

// Reads values from the body, either as whitespace tokens or as binary.
class PlyReader {
 public:
  PlyReader(std::string_view body, PlyFormat format)
      : body_(body), format_(format) {}

  bool Read(PlyType t, double* v) {
    if (format_ == PlyFormat::kAscii) {
      std::string_view tok;
      if (!NextToken(&tok)) return false;
      return ParseDouble(tok, v);
    }
    const size_t n = PlyTypeSize(t);
    if (pos_ + n > body_.size()) return false;
    unsigned char b[8];
    std::memcpy(b, body_.data() + pos_, n);
    pos_ += n;
    const bool host_le = IsHostLittleEndian();
    const bool file_le = format_ == PlyFormat::kBinaryLe;
    if (host_le != file_le) std::reverse(b, b + n);
    switch (t) {
      case PlyType::kInt8: { int8_t x; std::memcpy(&x, b, 1); *v = x; break; }
      case PlyType::kUint8: { uint8_t x; std::memcpy(&x, b, 1); *v = x; break; }
      case PlyType::kInt16: { int16_t x; std::memcpy(&x, b, 2); *v = x; break; }
      case PlyType::kUint16: { uint16_t x; std::memcpy(&x, b, 2); *v = x; break; }
      case PlyType::kInt32: { int32_t x; std::memcpy(&x, b, 4); *v = x; break; }
      case PlyType::kUint32: { uint32_t x; std::memcpy(&x, b, 4); *v = x; break; }
      case PlyType::kFloat32: { float x; std::memcpy(&x, b, 4); *v = x; break; }
      case PlyType::kFloat64: { double x; std::memcpy(&x, b, 8); *v = x; break; }
    }
    return true;
  }

  uint64_t Remaining() const { return body_.size() - pos_; }

 private:
  static bool IsHostLittleEndian() {
    const uint16_t one = 1;
    unsigned char c;
    std::memcpy(&c, &one, 1);
    return c == 1;
  }

  bool NextToken(std::string_view* tok) {
    while (pos_ < body_.size() &&
           std::isspace(static_cast<unsigned char>(body_[pos_]))) {
      ++pos_;
    }
    if (pos_ >= body_.size()) return false;
    size_t end = pos_;
    while (end < body_.size() &&
           !std::isspace(static_cast<unsigned char>(body_[end]))) {
      ++end;
    }
    *tok = body_.substr(pos_, end - pos_);
    pos_ = end;
    return true;
  }

  std::string_view body_;
  PlyFormat format_;
  size_t pos_ = 0;
};

StatusOr<Mesh> ParsePly(const std::string& data, const std::string& name) {
  auto bad = [&](const std::string& why) {
    return InvalidArgumentError("bad PLY " + name + ": " + why);
  };
  // Header: lines up to "end_header", each terminated by \n (\r\n tolerated).
  size_t pos = 0;
  auto next_line = [&](std::string* line) {
    if (pos >= data.size()) return false;
    size_t end = data.find('\n', pos);
    if (end == std::string::npos) end = data.size();
    *line = data.substr(pos, end - pos);
    if (!line->empty() && line->back() == '\r') line->pop_back();
    pos = std::min(data.size(), end + 1);
    return true;
  };
  std::string line;
  if (!next_line(&line) || line != "ply") return bad("missing 'ply' magic");
  bool have_format = false;
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  bool ended = false;
  while (next_line(&line)) {
    const auto tok = SplitWs(line);
    if (tok.empty()) continue;
    const std::string key(tok[0]);
    if (key == "end_header") {
      ended = true;
      break;
    }
    if (key == "comment" || key == "obj_info") continue;
    if (key == "format") {
      if (tok.size() < 2) return bad("format line");
      if (tok[1] == "ascii") format = PlyFormat::kAscii;
      else if (tok[1] == "binary_little_endian") format = PlyFormat::kBinaryLe;
      else if (tok[1] == "binary_big_endian") format = PlyFormat::kBinaryBe;
      else return bad("unknown format " + std::string(tok[1]));
      have_format = true;
    } else if (key == "element") {
      int64_t count = 0;
      if (tok.size() != 3 || !ParseInt(tok[2], &count) || count < 0) {
        return bad("element line '" + line + "'");
      }
      elements.push_back({std::string(tok[1]), static_cast<uint64_t>(count), {}});
    } else if (key == "property") {
      if (elements.empty()) return bad("property before element");
      PlyProperty p;
      if (tok.size() == 5 && tok[1] == "list") {
        p.is_list = true;
        if (!ParsePlyType(std::string(tok[2]), &p.count_type) ||
            !ParsePlyType(std::string(tok[3]), &p.type)) {
          return bad("list property types in '" + line + "'");
        }
        if (p.count_type == PlyType::kFloat32 || p.count_type == PlyType::kFloat64) {
          return bad("floating-point list count");
        }
        p.name = std::string(tok[4]);
      } else if (tok.size() == 3) {
        if (!ParsePlyType(std::string(tok[1]), &p.type)) {
          return bad("property type in '" + line + "'");
        }
        p.name = std::string(tok[2]);
      } else {
        return bad("property line '" + line + "'");
      }
      elements.back().properties.push_back(p);
    } else {
      return bad("unknown header line '" + line + "'");
    }
  }
  if (!ended) return bad("no end_header");
  if (!have_format) return bad("no format line");

  PlyReader reader(std::string_view(data).substr(pos), format);
  // Counts must fit in what is left of the file: every element needs at
  // least one byte per scalar (binary) or two characters per value (ascii).
  for (const auto& e : elements) {
    uint64_t min_bytes = 0;
    for (const auto& p : e.properties) {
      min_bytes += format == PlyFormat::kAscii
                       ? 2
                       : PlyTypeSize(p.is_list ? p.count_type : p.type);
    }
    if (min_bytes > 0 && e.count > reader.Remaining() / min_bytes) {
      return bad("element '" + e.name + "' claims " + std::to_string(e.count) +
                 " entries, more than the file holds");
    }
  }

  Mesh mesh;
  bool vertices_done = false;
  for (const auto& e : elements) {
    const bool is_vertex = e.name == "vertex";
    const bool is_face = e.name == "face";
    int ix = -1, iy = -1, iz = -1, ir = -1, ig = -1, ib = -1, il = -1;
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const auto& n = e.properties[k].name;
      const bool list = e.properties[k].is_list;
      if (!list && n == "x") ix = static_cast<int>(k);
      if (!list && n == "y") iy = static_cast<int>(k);
      if (!list && n == "z") iz = static_cast<int>(k);
      if (!list && (n == "red" || n == "r" || n == "diffuse_red")) ir = static_cast<int>(k);
      if (!list && (n == "green" || n == "g" || n == "diffuse_green")) ig = static_cast<int>(k);
      if (!list && (n == "blue" || n == "b" || n == "diffuse_blue")) ib = static_cast<int>(k);
      if (list && (n == "vertex_indices" || n == "vertex_index")) il = static_cast<int>(k);
    }
    const bool has_color = ir >= 0 && ig >= 0 && ib >= 0;
    if (is_vertex) {
      if (ix < 0 || iy < 0 || iz < 0) return bad("vertex element lacks x/y/z");
      if (e.count > kMaxVertices) return bad("too many vertices");
      mesh.vertices.reserve(e.count);
      if (has_color) mesh.vertex_colors.reserve(e.count);
    }
    if (is_face && il < 0) return bad("face element lacks vertex_indices");
    if (is_face && !vertices_done) return bad("face element before vertex element");
    std::vector<double> vals(e.properties.size());
    std::vector<int64_t> poly;
    for (uint64_t i = 0; i < e.count; ++i) {
      poly.clear();
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const auto& p = e.properties[k];
        if (!p.is_list) {
          if (!reader.Read(p.type, &vals[k])) {
            return bad("truncated or malformed data in element '" + e.name + "'");
          }
          continue;
        }
        double count = 0;
        if (!reader.Read(p.count_type, &count) || count < 0 ||
            count != std::floor(count) ||
            count > static_cast<double>(kMaxPolygonSides)) {
          return bad("bad list length in element '" + e.name + "'");
        }
        for (int64_t j = 0; j < static_cast<int64_t>(count); ++j) {
          double v = 0;
          if (!reader.Read(p.type, &v)) {
            return bad("truncated list in element '" + e.name + "'");
          }
          if (is_face && static_cast<int>(k) == il) {
            if (v != std::floor(v) || v < 0 ||
                v >= static_cast<double>(mesh.vertices.size())) {
              return bad("face " + std::to_string(i) + " indexes a vertex out of range");
            }
            poly.push_back(static_cast<int64_t>(v));
          }
        }
      }
      if (is_vertex) {
        const Eigen::Vector3f p(static_cast<float>(vals[ix]),
                                static_cast<float>(vals[iy]),
                                static_cast<float>(vals[iz]));
        if (!p.allFinite()) return bad("vertex " + std::to_string(i) + " is not finite");
        mesh.vertices.push_back(p);
        if (has_color) {
          Eigen::Vector3f c(
              static_cast<float>(vals[ir] / PlyColorScale(e.properties[ir].type)),
              static_cast<float>(vals[ig] / PlyColorScale(e.properties[ig].type)),
              static_cast<float>(vals[ib] / PlyColorScale(e.properties[ib].type)));
          if (!c.allFinite()) return bad("vertex colour is not finite");
          mesh.vertex_colors.push_back(c.cwiseMax(0.0f).cwiseMin(1.0f));
        }
      } else if (is_face) {
        Eigen::Vector3f c;
        if (has_color) {
          c = Eigen::Vector3f(
              static_cast<float>(vals[ir] / PlyColorScale(e.properties[ir].type)),
              static_cast<float>(vals[ig] / PlyColorScale(e.properties[ig].type)),
              static_cast<float>(vals[ib] / PlyColorScale(e.properties[ib].type)));
          if (!c.allFinite()) return bad("face colour is not finite");
          c = c.cwiseMax(0.0f).cwiseMin(1.0f);
        }
        AddPolygon(poly, &mesh, has_color ? &c : nullptr);
      }
    }
    if (is_vertex) vertices_done = true;
  }
  if (!vertices_done) return bad("no vertex element");
  // Face colours win over vertex colours; keep only one representation.
  if (!mesh.face_colors.empty()) {
    if (mesh.face_colors.size() != mesh.faces.size()) mesh.face_colors.clear();
    else mesh.vertex_colors.clear();
  }
  return mesh;
}

// --- OBJ ---------------------------------------------------------------------

StatusOr<Mesh> ParseObj(const std::string& data, const std::string& name) {
  auto bad = [&](size_t line_no, const std::string& why) {
    return InvalidArgumentError("bad OBJ " + name + " line " +
                                std::to_string(line_no) + ": " + why);
  };
  Mesh mesh;
  std::vector<Eigen::Vector3f> colors;
  bool all_colored = true;
  std::vector<std::vector<int64_t>> polygons;
  size_t pos = 0, line_no = 0;
  while (pos < data.size()) {
    size_t end = data.find('\n', pos);
    if (end == std::string::npos) end = data.size();
    std::string_view line(data.data() + pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (const size_t hash = line.find('#'); hash != std::string_view::npos) {
      line = line.substr(0, hash);
    }
    const auto tok = SplitWs(line);
    if (tok.empty()) continue;
    if (tok[0] == "v") {
      if (tok.size() != 4 && tok.size() != 5 && tok.size() != 7 && tok.size() != 8) {
        return bad(line_no, "vertex needs 3, 4, 6 or 7 numbers");
      }
      double v[7] = {0, 0, 0, 1, 0, 0, 0};
      for (size_t k = 1; k < tok.size(); ++k) {
        if (!ParseDouble(tok[k], &v[k - 1])) return bad(line_no, "bad number");
      }
      Eigen::Vector3f p(static_cast<float>(v[0]), static_cast<float>(v[1]),
                        static_cast<float>(v[2]));
      if (tok.size() == 5) {  // homogeneous w
        if (v[3] == 0.0) return bad(line_no, "vertex w is 0");
        p /= static_cast<float>(v[3]);
      }
      if (!p.allFinite()) return bad(line_no, "vertex is not finite");
      if (mesh.vertices.size() >= kMaxVertices) return bad(line_no, "too many vertices");
      mesh.vertices.push_back(p);
      if (tok.size() >= 7) {
        Eigen::Vector3f c(static_cast<float>(v[3]), static_cast<float>(v[4]),
                          static_cast<float>(v[5]));
        if (!c.allFinite()) return bad(line_no, "colour is not finite");
        // Some exporters write 0-255.
        if (c.maxCoeff() > 1.0f) c /= 255.0f;
        colors.push_back(c.cwiseMax(0.0f).cwiseMin(1.0f));
      } else {
        all_colored = false;
      }
    } else if (tok[0] == "f") {
      if (tok.size() < 4) return bad(line_no, "face needs at least 3 vertices");
      if (tok.size() - 1 > kMaxPolygonSides) return bad(line_no, "face too large");
      std::vector<int64_t> poly;
      for (size_t k = 1; k < tok.size(); ++k) {
        std::string_view ref = tok[k];
        ref = ref.substr(0, ref.find('/'));
        int64_t idx = 0;
        if (!ParseInt(ref, &idx) || idx == 0) return bad(line_no, "bad vertex index");
        const int64_t n = static_cast<int64_t>(mesh.vertices.size());
        if (idx < 0) {
          idx = n + idx;
          if (idx < 0) return bad(line_no, "relative index before the first vertex");
        } else {
          idx -= 1;
        }
        poly.push_back(idx);
      }
      polygons.push_back(std::move(poly));
    }
    // vt, vn, g, o, s, usemtl, mtllib, l, p ... carry nothing we render.
  }
  const int64_t n = static_cast<int64_t>(mesh.vertices.size());
  for (const auto& poly : polygons) {
    for (int64_t idx : poly) {
      if (idx >= n) {
        return InvalidArgumentError("bad OBJ " + name + ": face indexes vertex " +
                                    std::to_string(idx + 1) + " of " +
                                    std::to_string(n));
      }
    }
    AddPolygon(poly, &mesh, nullptr);
  }
  if (all_colored && !colors.empty()) mesh.vertex_colors = std::move(colors);
  return mesh;
}

// --- writing -----------------------------------------------------------------

void PutLe32(std::string* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

void PutFloatLe(std::string* out, float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  PutLe32(out, u);
}

uint8_t ToByte(float c) {
  return static_cast<uint8_t>(std::lround(std::clamp(c, 0.0f, 1.0f) * 255.0f));
}

}  // namespace

StatusOr<Mesh> LoadMesh(const std::filesystem::path& path) {
  const std::string ext = Lower(path.extension().string());
  if (ext != ".ply" && ext != ".obj") {
    return InvalidArgumentError("unknown mesh extension '" + ext + "' of " +
                                path.string() + " (want .ply or .obj)");
  }
  std::string data;
  MUGSHOT_RETURN_IF_ERROR(ReadFile(path, &data));
  try {
    StatusOr<Mesh> mesh = ext == ".ply" ? ParsePly(data, path.string())
                                        : ParseObj(data, path.string());
    if (!mesh.ok()) return mesh.status();
    MUGSHOT_RETURN_IF_ERROR(mesh->Validate());
    if (mesh->faces.empty()) {
      return InvalidArgumentError("mesh " + path.string() + " has no faces");
    }
    return mesh;
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("out of memory loading " + path.string());
  } catch (const std::exception& e) {
    return InternalError("loading " + path.string() + ": " + e.what());
  }
}

Status SaveMesh(const Mesh& mesh, const std::filesystem::path& path,
                bool ascii) {
  MUGSHOT_RETURN_IF_ERROR(mesh.Validate());
  const std::string ext = Lower(path.extension().string());
  std::string out;
  try {
    if (ext == ".obj") {
      std::ostringstream s;
      s.imbue(std::locale::classic());
      s.precision(9);
      s << "# written by mugshot::sim\n";
      const bool vc = !mesh.vertex_colors.empty();
      for (size_t i = 0; i < mesh.vertices.size(); ++i) {
        const auto& v = mesh.vertices[i];
        s << "v " << v.x() << ' ' << v.y() << ' ' << v.z();
        if (vc) {
          const auto& c = mesh.vertex_colors[i];
          s << ' ' << c.x() << ' ' << c.y() << ' ' << c.z();
        }
        s << '\n';
      }
      for (const auto& f : mesh.faces) {
        s << "f " << f[0] + 1 << ' ' << f[1] + 1 << ' ' << f[2] + 1 << '\n';
      }
      out = s.str();
    } else if (ext == ".ply") {
      const bool vc = !mesh.vertex_colors.empty();
      const bool fc = !mesh.face_colors.empty();
      std::ostringstream h;
      h.imbue(std::locale::classic());
      h.precision(9);
      h << "ply\nformat " << (ascii ? "ascii" : "binary_little_endian")
        << " 1.0\ncomment written by mugshot::sim\n"
        << "element vertex " << mesh.vertices.size() << "\n"
        << "property float x\nproperty float y\nproperty float z\n";
      if (vc) h << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
      h << "element face " << mesh.faces.size() << "\n"
        << "property list uchar int vertex_indices\n";
      if (fc) h << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
      h << "end_header\n";
      if (ascii) {
        for (size_t i = 0; i < mesh.vertices.size(); ++i) {
          const auto& v = mesh.vertices[i];
          h << v.x() << ' ' << v.y() << ' ' << v.z();
          if (vc) {
            const auto& c = mesh.vertex_colors[i];
            h << ' ' << int{ToByte(c.x())} << ' ' << int{ToByte(c.y())} << ' '
              << int{ToByte(c.z())};
          }
          h << '\n';
        }
        for (size_t f = 0; f < mesh.faces.size(); ++f) {
          const auto& t = mesh.faces[f];
          h << "3 " << t[0] << ' ' << t[1] << ' ' << t[2];
          if (fc) {
            const auto& c = mesh.face_colors[f];
            h << ' ' << int{ToByte(c.x())} << ' ' << int{ToByte(c.y())} << ' '
              << int{ToByte(c.z())};
          }
          h << '\n';
        }
        out = h.str();
      } else {
        out = h.str();
        for (size_t i = 0; i < mesh.vertices.size(); ++i) {
          const auto& v = mesh.vertices[i];
          PutFloatLe(&out, v.x());
          PutFloatLe(&out, v.y());
          PutFloatLe(&out, v.z());
          if (vc) {
            for (int k = 0; k < 3; ++k) {
              out.push_back(static_cast<char>(ToByte(mesh.vertex_colors[i][k])));
            }
          }
        }
        for (size_t f = 0; f < mesh.faces.size(); ++f) {
          out.push_back(3);
          for (int k = 0; k < 3; ++k) {
            PutLe32(&out, static_cast<uint32_t>(mesh.faces[f][k]));
          }
          if (fc) {
            for (int k = 0; k < 3; ++k) {
              out.push_back(static_cast<char>(ToByte(mesh.face_colors[f][k])));
            }
          }
        }
      }
    } else {
      return InvalidArgumentError("unknown mesh extension '" + ext + "'");
    }
  } catch (const std::exception& e) {
    return InternalError(std::string("encoding mesh: ") + e.what());
  }
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return InternalError("cannot create " + path.string());
  f.write(out.data(), static_cast<std::streamsize>(out.size()));
  if (!f) return InternalError("cannot write " + path.string());
  return OkStatus();
}

}  // namespace mugshot::sim
