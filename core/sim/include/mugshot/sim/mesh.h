// Triangle meshes for the virtual sensor: the in-memory type, PLY/OBJ I/O and
// the few editing helpers the procedural objects are built with.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot::sim {

// An indexed triangle mesh. A plain value type (copyable, thread-compatible).
// Units are metres. Colours are linear RGB albedo in [0, 1].
//
// Colour precedence when rendering: face_colors (if non-empty, one per face)
// beat vertex_colors (if non-empty, one per vertex, interpolated across the
// face), which beat base_color. Faces are two-sided: the renderer neither
// culls nor cares about winding, so open shells (a mug's inside) render.
//
// Object meshes used in scenes follow one convention: z up, the base resting
// on z = 0 and the vertical axis through the origin (NormalizeToBase does it).
struct Mesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> faces;
  std::vector<Eigen::Vector3f> vertex_colors;
  std::vector<Eigen::Vector3f> face_colors;
  Eigen::Vector3f base_color = Eigen::Vector3f(0.7f, 0.7f, 0.7f);

  // kInvalidArgument unless every index is in range, every coordinate and
  // colour is finite and the colour arrays are empty or of matching size.
  Status Validate() const;

  // Appends `other` transformed by `transform`. Colours are carried over:
  // if either mesh has face colours the result has face colours for all faces
  // (faces without their own take their mesh's per-face resolved colour).
  void Append(const Mesh& other,
              const Eigen::Affine3f& transform = Eigen::Affine3f::Identity());

  // Axis-aligned bounds; both zero for an empty mesh.
  Eigen::Vector3f MinCorner() const;
  Eigen::Vector3f MaxCorner() const;

  // Colour of face f as the renderer sees it at its centroid.
  Eigen::Vector3f FaceColor(size_t f) const;
};

// Applies `transform` to every vertex.
void TransformMesh(Mesh& mesh, const Eigen::Affine3f& transform);

// Shifts the mesh so its lowest point lies on z = 0 and the centre of its
// x/y bounding box on the z axis.
void NormalizeToBase(Mesh& mesh);

// Assigns face_colors from a colour function of the face centroid (in mesh
// coordinates), e.g. for printed patterns. Tessellate finely enough that the
// faces resolve the pattern.
void PaintFaces(Mesh& mesh,
                const std::function<Eigen::Vector3f(const Eigen::Vector3f&)>&
                    color_of_point);

// Largest distance of a vertex from the z axis: the radius of a circle on the
// ground that contains the mesh's footprint.
float FootprintRadius(const Mesh& mesh);

// Loads a PLY (ascii, binary_little_endian, binary_big_endian) or Wavefront
// OBJ file, chosen by extension (.ply / .obj, case-insensitive). Polygons are
// fan-triangulated. PLY: vertex x/y/z (float or double) and optional
// red/green/blue (uchar 0-255 or float 0-1); face vertex_indices or
// vertex_index lists; other elements and properties are skipped. OBJ: v lines
// with optional r g b, f lines with v, v/vt, v//vn, v/vt/vn and negative
// (relative) indices; everything else is ignored.
// Errors: kNotFound (no such file), kInvalidArgument (unknown extension,
// malformed or truncated file, index out of range, non-finite values, or
// counts larger than the file can hold). Never throws; thread-safe.
StatusOr<Mesh> LoadMesh(const std::filesystem::path& path);

// Writes a PLY (binary little endian unless `ascii`) or OBJ, by extension.
// PLY keeps vertex colours (or face colours as face properties) as uchar; OBJ
// keeps vertex colours as the common "v x y z r g b" extension.
// Errors: kInvalidArgument (bad mesh, unknown extension), kInternal (I/O).
Status SaveMesh(const Mesh& mesh, const std::filesystem::path& path,
                bool ascii = false);

}  // namespace mugshot::sim
