// Internal to libgraph: sparse forward solves with a Cholesky factor along elimination-tree
// paths — the joint marginals of a few frames, for the batch marginals (L Lᵀ) and the recursive
// estimator (L D Lᵀ). With ŷ = L⁻¹ e (scaled by D^(-1/2) for L D Lᵀ), the inverse of the matrix
// at rows u, v is Σ_k ŷ_u[k] ŷ_v[k], and ŷ is nonzero only on the path from its row to the root.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace atnet::graph::detail {

// A simplicial factor by column: column j's entries are x[p[j]] .., the diagonal first, then the
// rows below in increasing order (i), count[j] of them (null: p[j + 1] − p[j]). With `ldl` the
// diagonal holds D_j and L is unit.
struct FactorColumns {
  int n = 0;
  const int* p = nullptr;
  const int* count = nullptr;
  const int* i = nullptr;
  const double* x = nullptr;
  bool ldl = false;

  int entries(int j) const { return count ? count[j] : p[j + 1] - p[j]; }
  // The elimination tree: a column's parent is its first row below the diagonal.
  int parent(int j) const { return entries(j) > 1 ? i[p[j] + 1] : -1; }
};

// The union of the elimination-tree paths from the rows `starts` to the root, increasing.
// `mark` (n entries, all zero) is left zero.
inline std::vector<int> etree_paths(const FactorColumns& L, const std::vector<int>& starts,
                                    std::vector<char>& mark) {
  if (mark.size() < static_cast<std::size_t>(L.n)) mark.assign(L.n, 0);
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
    if (!L.ldl) {  // L Lᵀ: divide by the pivot, then eliminate
      const double inv = 1.0 / L.x[b];
      for (std::size_t r = 0; r < m; ++r) wj[r] *= inv;
    }
    for (int q = b + 1; q < e; ++q) {
      double* wi = &wide[m * L.i[q]];
      const double l = L.x[q];
      for (std::size_t r = 0; r < m; ++r) wi[r] -= l * wj[r];
    }
    if (L.ldl) {  // L D Lᵀ: eliminate with unit L, then scale by D^(-1/2)
      const double s = 1.0 / std::sqrt(L.x[b]);
      for (std::size_t r = 0; r < m; ++r) wj[r] *= s;
    }
  }
}

}  // namespace atnet::graph::detail
