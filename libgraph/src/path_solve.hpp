// Internal to libgraph: sparse forward solves with a Cholesky factor along elimination-tree
// paths — the joint marginals of a few frames. With ŷ = L⁻¹ e, the inverse of the matrix at rows
// u, v is Σ_k ŷ_u[k] ŷ_v[k], and ŷ is nonzero only on the path from its row to the root. The
// union of paths serves the batch marginals' scalar factor (CHOLMOD's) and the recursive
// estimator's block one (IncrementalCholesky); the forward solve here is the scalar one.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace atnet::graph::detail {

// A simplicial L Lᵀ factor by column: column j's entries are x[p[j]] .. x[p[j + 1]], the
// diagonal first, then the rows below in increasing order (i).
struct FactorColumns {
  int n = 0;
  const int* p = nullptr;
  const int* i = nullptr;
  const double* x = nullptr;

  int entries(int j) const { return p[j + 1] - p[j]; }
  // The elimination tree: a column's parent is its first row below the diagonal.
  int parent(int j) const { return entries(j) > 1 ? i[p[j] + 1] : -1; }
};

// The union of the elimination-tree paths from the rows `starts` to the root, increasing, in a
// factor L with L.n columns and L.parent(j). `mark` (all zero) is left zero.
template <class Tree>
std::vector<int> etree_paths(const Tree& L, const std::vector<int>& starts,
                             std::vector<char>& mark) {
  if (mark.size() < static_cast<std::size_t>(L.n))  // (grown geometrically: L.n may grow by one)
    mark.resize(std::max(static_cast<std::size_t>(L.n), 2 * mark.size()), 0);
  std::vector<int> path;
  for (int k : starts)
    for (int j = k; j != -1 && !mark[j]; j = L.parent(j)) {
      mark[j] = 1;
      path.push_back(j);
    }
  std::sort(path.begin(), path.end());
  for (int j : path) mark[j] = 0;
  return path;
}

// ŷ_r for every start r at once, on `path` (etree_paths of the same starts): `wide` holds
// m = starts.size() interleaved values per row (wide[m·row + r]) and must be zero on the path's
// rows; on return those rows hold ŷ (the caller reads them and sets them back to zero).
inline void forward_paths(const FactorColumns& L, const std::vector<int>& starts,
                          const std::vector<int>& path, std::vector<double>& wide) {
  const std::size_t m = starts.size();
  if (wide.size() < m * static_cast<std::size_t>(L.n)) wide.assign(m * L.n, 0.0);
  for (std::size_t r = 0; r < m; ++r) wide[m * starts[r] + r] = 1.0;
  for (int j : path) {
    double* wj = &wide[m * j];
    const int b = L.p[j], e = b + L.entries(j);
    const double inv = 1.0 / L.x[b];  // divide by the pivot, then eliminate
    for (std::size_t r = 0; r < m; ++r) wj[r] *= inv;
    for (int q = b + 1; q < e; ++q) {
      double* wi = &wide[m * L.i[q]];
      const double l = L.x[q];
      for (std::size_t r = 0; r < m; ++r) wi[r] -= l * wj[r];
    }
  }
}

}  // namespace atnet::graph::detail
