#include "mugshot/sim/mesh.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace mugshot::sim {
namespace {

bool Finite(const Eigen::Vector3f& v) { return v.allFinite(); }

}  // namespace

Status Mesh::Validate() const {
  if (!vertex_colors.empty() && vertex_colors.size() != vertices.size()) {
    return InvalidArgumentError("mesh has " +
                                std::to_string(vertex_colors.size()) +
                                " vertex colours for " +
                                std::to_string(vertices.size()) + " vertices");
  }
  if (!face_colors.empty() && face_colors.size() != faces.size()) {
    return InvalidArgumentError("mesh has " +
                                std::to_string(face_colors.size()) +
                                " face colours for " +
                                std::to_string(faces.size()) + " faces");
  }
  for (size_t i = 0; i < vertices.size(); ++i) {
    if (!Finite(vertices[i])) {
      return InvalidArgumentError("mesh vertex " + std::to_string(i) +
                                  " is not finite");
    }
  }
  const int n = static_cast<int>(vertices.size());
  for (size_t f = 0; f < faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      if (faces[f][k] < 0 || faces[f][k] >= n) {
        return InvalidArgumentError("mesh face " + std::to_string(f) +
                                    " indexes vertex " +
                                    std::to_string(faces[f][k]) + " of " +
                                    std::to_string(n));
      }
    }
  }
  for (const auto& c : vertex_colors) {
    if (!Finite(c)) return InvalidArgumentError("non-finite vertex colour");
  }
  for (const auto& c : face_colors) {
    if (!Finite(c)) return InvalidArgumentError("non-finite face colour");
  }
  if (!Finite(base_color)) return InvalidArgumentError("non-finite colour");
  return OkStatus();
}

Eigen::Vector3f Mesh::FaceColor(size_t f) const {
  if (!face_colors.empty()) return face_colors[f];
  if (!vertex_colors.empty()) {
    const auto& t = faces[f];
    return (vertex_colors[t[0]] + vertex_colors[t[1]] + vertex_colors[t[2]]) /
           3.0f;
  }
  return base_color;
}

void Mesh::Append(const Mesh& other, const Eigen::Affine3f& transform) {
  if (vertices.empty() && faces.empty()) {
    *this = other;
    TransformMesh(*this, transform);
    return;
  }
  // Keep the cheapest representation that loses neither mesh's colours.
  const bool both_vertex = face_colors.empty() && other.face_colors.empty() &&
                           !vertex_colors.empty() &&
                           !other.vertex_colors.empty();
  const bool both_plain = face_colors.empty() && other.face_colors.empty() &&
                          vertex_colors.empty() &&
                          other.vertex_colors.empty() &&
                          base_color == other.base_color;
  const bool use_face = !both_vertex && !both_plain;
  if (use_face && face_colors.size() != faces.size()) {
    std::vector<Eigen::Vector3f> fc(faces.size());
    for (size_t f = 0; f < faces.size(); ++f) fc[f] = FaceColor(f);
    face_colors = std::move(fc);
  }
  const int offset = static_cast<int>(vertices.size());
  for (const auto& v : other.vertices) vertices.push_back(transform * v);
  for (const auto& t : other.faces) {
    faces.push_back(t + Eigen::Vector3i::Constant(offset));
  }
  if (use_face) {
    vertex_colors.clear();
    for (size_t f = 0; f < other.faces.size(); ++f) {
      face_colors.push_back(other.FaceColor(f));
    }
  } else if (both_vertex) {
    vertex_colors.insert(vertex_colors.end(), other.vertex_colors.begin(),
                         other.vertex_colors.end());
  }
}

Eigen::Vector3f Mesh::MinCorner() const {
  if (vertices.empty()) return Eigen::Vector3f::Zero();
  Eigen::Vector3f m = vertices[0];
  for (const auto& v : vertices) m = m.cwiseMin(v);
  return m;
}

Eigen::Vector3f Mesh::MaxCorner() const {
  if (vertices.empty()) return Eigen::Vector3f::Zero();
  Eigen::Vector3f m = vertices[0];
  for (const auto& v : vertices) m = m.cwiseMax(v);
  return m;
}

void TransformMesh(Mesh& mesh, const Eigen::Affine3f& transform) {
  for (auto& v : mesh.vertices) v = transform * v;
}

void NormalizeToBase(Mesh& mesh) {
  if (mesh.vertices.empty()) return;
  const Eigen::Vector3f lo = mesh.MinCorner();
  const Eigen::Vector3f hi = mesh.MaxCorner();
  const Eigen::Vector3f shift(-(lo.x() + hi.x()) / 2, -(lo.y() + hi.y()) / 2,
                              -lo.z());
  for (auto& v : mesh.vertices) v += shift;
}

void PaintFaces(Mesh& mesh,
                const std::function<Eigen::Vector3f(const Eigen::Vector3f&)>&
                    color_of_point) {
  mesh.face_colors.resize(mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& t = mesh.faces[f];
    const Eigen::Vector3f c =
        (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) /
        3.0f;
    mesh.face_colors[f] = color_of_point(c);
  }
  mesh.vertex_colors.clear();
}

float FootprintRadius(const Mesh& mesh) {
  float r2 = 0.0f;
  for (const auto& v : mesh.vertices) {
    r2 = std::max(r2, v.x() * v.x() + v.y() * v.y());
  }
  return std::sqrt(r2);
}

}  // namespace mugshot::sim
