// Union-find on a plain int array: parent[i] == i at a root. The passes
// that group cells, voxels, components or pixels keep their forest in
// storage of their own (a label image may double as one), so these are free
// functions on it. Private to mugshot_core; not thread-safe on a shared
// forest (finding compresses paths).
#pragma once

#include <utility>
#include <vector>

namespace mugshot::internal {

// The root of i, halving the path on the way (every other node then points
// to its grandparent). parent must hold a forest: every chain ends at a
// root.
inline int FindRoot(int* parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}
inline int FindRoot(std::vector<int>& parent, int i) {
  return FindRoot(parent.data(), i);
}

// Joins the sets of a and b under the lower of their roots, so that which
// node roots a set does not depend on the order of the joins.
inline void JoinLowerRoot(int* parent, int a, int b) {
  a = FindRoot(parent, a);
  b = FindRoot(parent, b);
  if (a == b) return;
  if (a > b) std::swap(a, b);
  parent[b] = a;
}
inline void JoinLowerRoot(std::vector<int>& parent, int a, int b) {
  JoinLowerRoot(parent.data(), a, b);
}

}  // namespace mugshot::internal
