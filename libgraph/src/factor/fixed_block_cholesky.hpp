/// @file
/// @brief A symmetric positive-definite block-sparse matrix with a fixed pattern of B × B blocks,
/// factored H = Pᵀ L Lᵀ P by an up-looking block Cholesky with fixed-size dense blocks.
///
/// The batch estimator's normal equations have one block per frame (B = 3 in 2-D, 6 in 3-D) and
/// one off-diagonal block per AT, so every scalar column of a block shares its pattern: working
/// on whole fixed-size blocks needs no BLAS calls and no per-factorisation permutation of the
/// matrix. The ordering (AMD on the blocks), the elimination tree and the whole pattern of L,
/// row by row, are a BlockPattern, analysed once (and shareable); factorize() is numeric only.
/// The normal equations are assembled into it by slots (slot, add), then factored and solved;
/// the marginals read the factor (factor_diagonal, factor_blocks). The elimination order comes
/// from amd_order (ordering.hpp).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <utility>
#include <vector>

#include "atnet/expected.hpp"

namespace atnet::graph {

/// The symbolic analysis of a block pattern, independent of the block size: the elimination
/// order (AMD on the blocks), the upper triangle of the reordered matrix, the elimination tree
/// and the whole pattern of L. Systems on the same pattern (the chordal relaxation's rotations
/// and translations and the normal equations of one network) share one.
struct BlockPattern {
  /// `pairs` as for FixedBlockCholesky.
  static std::shared_ptr<const BlockPattern> analyse(int blocks,
                                                     const std::vector<std::pair<int, int>>& pairs);
  /// ... in a given elimination order (order[k]: the block eliminated k-th).
  static std::shared_ptr<const BlockPattern> analyse(int blocks,
                                                     const std::vector<std::pair<int, int>>& pairs,
                                                     std::vector<int> order);
  int blocks = 0;
  std::vector<int> order;  ///< order[k]: the block eliminated k-th
  std::vector<int> pinv;   ///< pinv[b]: where block b is eliminated
  /// Upper triangle of P H Pᵀ by column k: rows a_row[a_start[k] ..) (< k), sorted.
  std::vector<int> a_start, a_row;
  /// L by column i: rows l_row[l_start[i] .. l_start[i + 1]) below the diagonal, increasing.
  std::vector<int> l_start, l_row;
  /// Row k's pattern of L, each column after those it depends on: r_col[r_start[k] ..) and the
  /// entry of L each is stored at (r_pos).
  std::vector<int> r_start, r_col, r_pos;
  std::vector<int> parent;       ///< the elimination tree (−1 at a root)
  std::vector<double> row_work;  ///< each row's cost in block products
};

template <int B>
class FixedBlockCholesky {
 public:
  using Block = Eigen::Matrix<double, B, B>;

  /// `pairs` lists the off-diagonal blocks (i ≠ j, either order, duplicates allowed) of a matrix
  /// of `blocks` × `blocks` blocks; diagonal blocks always exist. `block_size` must be B (it
  /// keeps the constructors alike for the assembly code).
  FixedBlockCholesky(int block_size, int blocks, const std::vector<std::pair<int, int>>& pairs);
  /// On an analysed pattern (shared, not copied).
  FixedBlockCholesky(int block_size, std::shared_ptr<const BlockPattern> pattern);
  const std::shared_ptr<const BlockPattern>& pattern() const { return s_; }

  int block_size() const { return B; }
  int blocks() const { return n_; }
  int dimension() const { return B * n_; }

  /// Where block (i, j) lives; computed once per AT, then used every iteration.
  struct Slot {
    int index = 0;  // ≥ 0: an off-diagonal block; −1 − k: the k-th diagonal block eliminated
    bool transposed = false;
  };
  Slot slot(int i, int j) const;

  void set_zero();
  /// H(i, j) += M; for a diagonal slot only the upper triangle of M is read.
  void add(const Slot& s, const Block& M);
  /// H(k, k) += v for scalar row k.
  void add_diagonal(int k, double v);
  double diagonal(int k) const;

  /// Factor with up to `threads` threads (default 1): disjoint subtrees of the elimination tree
  /// go to different threads, the rows above them follow on one. Every row is computed by the
  /// same operations in the same order whatever the count, so the factor is bitwise the same.
  /// A matrix whose factorisation costs fewer than `min_work` block products stays on one.
  void set_threads(int threads, double min_work = 2e4);
  int threads() const {
    return static_cast<int>(bins_.size()) > 1 ? static_cast<int>(bins_.size()) : 1;
  }

  /// Numeric factorisation. An Error names the first block where positive definiteness failed
  /// (or a pivot was not finite); failed_block() gives it.
  Status factorize();
  int failed_block() const { return failed_block_; }
  /// Solves H X = rhs with the current factor (each column of rhs a right-hand side).
  Eigen::MatrixXd solve(const Eigen::MatrixXd& rhs) const;

  /// L after factorize(): the diagonal block of the k-th column eliminated (lower triangular),
  /// and all blocks below the diagonal at the pattern's l_row positions (column i's at
  /// l_start[i] .. l_start[i + 1]).
  const Block& factor_diagonal(int k) const { return l_diag_[k]; }
  /// Its inverse (lower triangular).
  const Block& factor_diagonal_inverse(int k) const { return l_diag_inv_[k]; }
  const Block* factor_blocks() const { return l_.data(); }
  /// Hands over the blocks below the diagonal (as factor_blocks() laid them out) without a
  /// copy; the factor is not to be read afterwards (until the next factorize()).
  std::vector<Block> release_factor_blocks() { return std::move(l_); }

  /// Number of scalar nonzeros of L (its lower triangle, diagonal blocks counted in full).
  double factor_nonzeros() const;

 private:
  std::shared_ptr<const BlockPattern> s_;
  int n_;
  int failed_block_ = -1;
  // H by column of P H Pᵀ: diagonal blocks (full; the upper triangle is read) and the
  // off-diagonal blocks at the pattern's a_row positions.
  std::vector<Block> diag_;
  std::vector<Block> a_;
  // L's blocks at the pattern's l_row positions, and the inverse of each diagonal block.
  std::vector<Block> l_, l_diag_, l_diag_inv_;
  // The threads' rows (each ascending) and the rows after them; empty bins_: one thread.
  std::vector<std::vector<int>> bins_;
  std::vector<int> top_;
  std::vector<Block> work_;  // zero between rows

  bool factor_row(int k);  // false: row k's pivot block is not positive definite
};

extern template class FixedBlockCholesky<2>;
extern template class FixedBlockCholesky<3>;
extern template class FixedBlockCholesky<4>;  // the certificate matrix in 3-D (certify.cpp)
extern template class FixedBlockCholesky<6>;

}  // namespace atnet::graph
