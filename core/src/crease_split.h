// Splitting one segmented cluster of an organized frame into the objects
// that touch inside it, along concave creases: a box standing on a box, two
// boxes side by side, a can against a box. Where two solid objects meet, the
// visible surface folds inwards (the upper box's side meets the lower box's
// top at a concave edge); one object's own surface folds outwards (convex
// edges) or bends smoothly. This is the local-convexity criterion of
// LCCP (Stein et al., CVPR 2014) on image cells instead of supervoxels.
// Where no crease shows (a box standing on a flat box with its front flush
// with the lower box's front, one plane from the table up), the lower box's
// top, visible beside the upper box, parts them instead: the support
// relation, a box resting on a box rather than on the table.
// Private to mugshot_core.
//
// Contract: pure, no state, safe to call concurrently. Lengths in metres,
// angles in degrees. Non-finite points are skipped. A scene that is not
// organized (height 1) returns the objects unchanged. Cost: linear in the
// clusters' points (one pass to fill the cells, one 3x3 eigen problem per
// cell, one pass to label the points).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/segmentation.h"

namespace mugshot {
namespace internal {

struct CreaseRule {
  // Cells are cell_px x cell_px pixels: at a Kinect's 525 px focal length
  // and 1 m, 8 px are 1.5 cm, enough points for a normal through its noise.
  int cell_px = 8;
  // A cell with fewer points, or flatter-than-this curvature failed
  // (lambda0 / sum of eigenvalues above it: the cell straddles an edge or
  // is noise), takes the piece of its nearest good cell and joins nothing.
  int min_cell_points = 16;
  float max_curvature = 0.02f;
  // Two neighbouring cells are cut apart when their surfaces meet concavely
  // at more than this angle between their normals. A bowl's or a mug's
  // inside bends concavely by well under 30 degrees from one 1.5 cm cell
  // to the next; the crease between two boxes is near 90 degrees. Good
  // cells k apart across a band of edge cells are cut at k x concave_deg,
  // at most max_concave_deg: a smooth concave surface bends k times as much
  // over k cells, a crease does not.
  float concave_deg = 35.0f;
  float max_concave_deg = 60.0f;
  // Two nearly parallel surfaces (within parallel_deg) each more than
  // step_m off the other's plane are a step, not one surface: a box lying
  // across the edge of another, the top of a box and the top of the box it
  // stands on. Neighbouring cells across a step are cut; good cells across
  // a band of edge cells (too curved; they part the good cells on their two
  // sides) are judged as neighbours, except that a step gives no evidence
  // there (a mug's front wall and the inside of its back wall, seen over
  // the rim).
  float parallel_deg = 25.0f;
  float step_m = 0.01f;
  // A piece is an object of its own only with at least this share of its
  // connected part of the cluster and min_points points; smaller pieces (a
  // mug's handle, a noisy fold) rejoin the neighbour they share the most
  // cell edges with.
  float min_piece_share = 0.2f;
  int min_points = 150;
  // A large piece is still part of the same object unless the two are
  // physically apart: side by side (their footprints on the plane overlap
  // by less than max_footprint_overlap of the smaller) and both standing on
  // the table (their 5th height percentiles below min_stack_height_m), or
  // one stacked on
  // the other (its base, the 5th height percentile, at least
  // min_stack_height_m above the table, sits within support_band_m of
  // up-facing cells, within support_deg of the plane's normal, that hold
  // min_support_share of the other's points: the top of the box below).
  float max_footprint_overlap = 0.5f;
  float min_stack_height_m = 0.02f;
  float support_deg = 20.0f;
  float support_band_m = 0.02f;
  float min_support_share = 0.1f;
  // The same support, without a crease: an object (after the crease split)
  // with a flat level of up-facing cells (within step_m of one height, at
  // least min_stack_height_m above the table, min_support_share of its
  // points) outside the footprint of everything above it (less than
  // max_footprint_overlap of the level inside it), with an up-facing top of
  // its own higher up, is two objects: the points more than step_m / 2
  // above the level, and the rest, if each holds min_piece_share of them.
  // A mug's or a tray's inside bottom lies inside its walls' footprint.
  // Side-by-side pieces of which one is hollow towards the sensor
  // (internal::ConcavityTowardSensor at least min_hollow, scene_refine.h's
  // HalvesRule::min_concavity) stay one object: a mug's or a bowl's inside
  // beside its outer wall, seen from above. A hollow object touching a box
  // then stays joined with it; two solid objects part.
  float min_hollow = 0.03f;
  // Side-by-side pieces whose points lie on one upright circle covering
  // min_revolution_arc_deg of it (each piece's median residual within
  // revolution_fit of the radius, or of revolution_noise_m, a Kinect's
  // depth noise at 1-1.5 m) are one solid of revolution and stay one: a
  // mug whose handle faces the sensor, creased down both sides of the
  // handle. A mug's front seen from the side spans about 180 degrees; a
  // box's corner or two cans side by side are centimetres off any circle.
  float min_revolution_arc_deg = 120.0f;
  float revolution_fit = 0.05f;
  float revolution_noise_m = 0.004f;
};

// Returns the clusters with every one split along its creases and at its
// support levels (each piece with its input indices, sorted, and its finite
// points), largest first.
// Parts of a cluster that are not connected on the image (the two halves a
// footprint merge joined) stay one object: only a connected part is split,
// and its largest piece stays with the cluster.
// plane: the supporting plane (segmentation.h's orientation); a zero
// normal returns the objects unchanged.
std::vector<ObjectCluster> SplitAtCreases(const Cloud& scene,
                                          std::vector<ObjectCluster> objects,
                                          const Eigen::Vector4f& plane,
                                          const CreaseRule& rule);

}  // namespace internal
}  // namespace mugshot
