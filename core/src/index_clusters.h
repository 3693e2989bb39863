// The clustered search of VfhIndex (index.cc,
// Options::Approximate::kClusters): an inverted file over the sqrt
// (Hellinger) vectors, probed with a dot-product proxy and re-ranked with
// the exact metric. Private to mugshot_core.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "index_kernels.h"
#include "index_strategy.h"

namespace mugshot {
namespace internal {

using RowMatrixXf =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Inverted file over the sqrt vectors: k-means centroids, and per list the
// member row numbers. A probe gathers the rows from the index's own
// matrices: per-list copies of the vectors would make the scan sequential
// but cost +1.2 KB per view (the memory target is 4 KB per view in all).
// Row numbers are those of the index's matrices; dead rows stay listed and
// are skipped. Not thread-safe: ClusteredSearch guards it.
struct Clusters {
  int dim = 0;
  RowMatrixXf centroids;       // nlist x dim
  Eigen::VectorXf half_norm2;  // 0.5 |c|^2
  // The centroids as internal::NearestCentroids reads them (CentroidsSet).
  std::unique_ptr<internal::CentroidPanels> panels;
  std::vector<std::vector<uint32_t>> rows;
  // Mean raw vector of each list's members when built (empty lists: 0):
  // L2 picks the same lists by these (see ClusteredSearch::SearchLists).
  RowMatrixXf raw_centroids;
  Eigen::VectorXf raw_half_norm2;

  // raw_centroids and raw_half_norm2 from the raw rows (row r of the
  // index's values at raw_rows + r * dim) of each list's members.
  void ComputeRawCentroids(const float* raw_rows);

  int nlist() const { return static_cast<int>(centroids.rows()); }

  // After `centroids` changed: their half norms and kernel layout.
  void CentroidsSet();

  void Insert(int list, uint32_t row, const float* /*s*/) {
    rows[list].push_back(row);
  }

  // Lists row `row`, whose sqrt vector is s, under its nearest centroid.
  void AddRow(uint32_t row, const float* s);
};

// Lloyd's k-means on a fixed-seed sample of the live rows, then every live
// row assigned; about sqrt(N) lists so a list holds about sqrt(N) rows.
// space_rows: dead.size() rows of dim floats (the sqrt vectors); dead[r]:
// row r is removed. Throws std::bad_alloc when out of memory.
std::unique_ptr<Clusters> BuildClusters(const float* space_rows, int dim,
                                        const std::vector<char>& dead);

// Searches the lists (see Options::Approximate::kClusters in index.h).
// VfhIndex builds them before the first search that needs them (Prepare),
// renumbering the rows in list order, and installs them (Install); a search
// that finds none builds them itself, without the renumbering. Rows added
// later join their nearest list. Thread-safety: see IndexStrategy; lists()
// and Install need rows.tree_mu held.
class ClusteredSearch final : public IndexStrategy {
 public:
  // cluster_probes, rerank: as in VfhIndex::Options.
  ClusteredSearch(int cluster_probes, std::size_t rerank)
      : cluster_probes_(cluster_probes), rerank_(rerank) {}

  void RowAdded(const IndexRows& rows, std::size_t row, bool moved) override;
  void Drop() override { lists_.reset(); }
  StatusOr<std::vector<Neighbor>> Search(
      const IndexRows& rows, const std::vector<float>& query,
      const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
      std::size_t want, Metric metric,
      const VfhIndex::Filter* accept) const override;

  // The lists, or null while none are built.
  const Clusters* lists() const { return lists_.get(); }
  // Makes c the lists; its row numbers must be those of the rows.
  void Install(std::unique_ptr<Clusters> c) { lists_ = std::move(c); }

 private:
  std::vector<Neighbor> SearchLists(const IndexRows& rows, const Clusters& cl,
                                    const std::vector<float>& query,
                                    const std::vector<double>& q_sqrt,
                                    const std::vector<double>& q_log,
                                    std::size_t want, Metric metric,
                                    const VfhIndex::Filter* accept) const;

  const int cluster_probes_;
  const std::size_t rerank_;
  // Holds row numbers, not pointers, so it survives the matrices moving.
  // Built lazily by Search under rows.tree_mu when VfhIndex did not.
  mutable std::unique_ptr<Clusters> lists_;
};

}  // namespace internal
}  // namespace mugshot
