// Internal to libgraph: forward solves with a block Cholesky factor along elimination-tree
// paths — the joint marginals of a few frames. With Ŵ = L⁻¹ E (E the identity at a block's
// rows), the inverse of the matrix at blocks u, v is Σ_j Ŵ_u[j]ᵀ Ŵ_v[j], and Ŵ is nonzero only
// on the path from its block to the root. One implementation serves the batch marginals'
// factor (FixedBlockCholesky) and the recursive estimator's (IncrementalCholesky).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <vector>

namespace atnet::graph::detail {

// The union of the elimination-tree paths from the columns `starts` to the root, increasing, in
// a factor with L.n columns and L.parent(j) (−1 at a root). `mark` (all zero) is left zero.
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

// Ŵ = L⁻¹ E on `path` (etree_paths of the same starts) for a factor of K × K blocks, where E
// has m = K · starts.size() columns: the identity at the rows of starts[a] in columns K a ...
// `L` gives, for column j: diagonal(j) (L_jj, lower triangular), below(j) blocks under it at
// block rows rows(j)[0 ..) with values blocks(j)[0 ..). `wide` holds a K × m block (column-
// major) per block row, at wide[K m row], and must be zero on the path's rows; on return those
// rows hold Ŵ (the caller reads them and sets them back to zero).
template <int K, class Columns>
void forward_block_paths(const Columns& L, const std::vector<int>& starts,
                         const std::vector<int>& path, std::vector<double>& wide) {
  using Block = Eigen::Matrix<double, K, K>;
  using Wide = Eigen::Map<Eigen::Matrix<double, K, Eigen::Dynamic>>;
  const int m = K * static_cast<int>(starts.size());
  const std::size_t per = static_cast<std::size_t>(K) * m;
  if (wide.size() < per * L.n) wide.resize(std::max(per * L.n, 2 * wide.size()), 0.0);
  auto at = [&](int row) { return Wide(&wide[per * row], K, m); };
  for (std::size_t a = 0; a < starts.size(); ++a)
    at(starts[a]).middleCols(K * static_cast<int>(a), K) += Block::Identity();
  for (int j : path) {
    Wide wj = at(j);
    L.diagonal(j).template triangularView<Eigen::Lower>().solveInPlace(wj);
    const int* rows = L.rows(j);
    const Block* l = L.blocks(j);
    for (int q = 0, e = L.below(j); q < e; ++q) at(rows[q]).noalias() -= l[q] * wj;
  }
}

}  // namespace atnet::graph::detail
