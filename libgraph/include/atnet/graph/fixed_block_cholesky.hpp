/// @file
/// @brief A symmetric positive-definite block-sparse matrix with a fixed pattern of B × B blocks,
/// factored H = Pᵀ L Lᵀ P by an up-looking block Cholesky with fixed-size dense blocks.
///
/// The batch estimator's normal equations have one block per frame (B = 3 in 2-D, 6 in 3-D) and
/// one off-diagonal block per AT, so every scalar column of a block shares its pattern: working
/// on whole fixed-size blocks needs no BLAS calls, no threads and no per-factorisation
/// permutation of the matrix. The ordering (AMD on the blocks), the elimination tree and the
/// whole pattern of L, row by row, are computed once at construction; factorize() is numeric
/// only. The interface is BlockCholesky's (slots, add, factorize, solve), without the factor
/// modifications, which need CHOLMOD.
#pragma once

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "atnet/expected.hpp"

namespace atnet::graph {

template <int B>
class FixedBlockCholesky {
 public:
  using Block = Eigen::Matrix<double, B, B>;

  /// `pairs` lists the off-diagonal blocks (i ≠ j, either order, duplicates allowed) of a matrix
  /// of `blocks` × `blocks` blocks; diagonal blocks always exist. `block_size` must be B (it
  /// keeps the constructor BlockCholesky's).
  FixedBlockCholesky(int block_size, int blocks, const std::vector<std::pair<int, int>>& pairs);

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
  int threads() const { return static_cast<int>(bins_.size()) > 1 ? static_cast<int>(bins_.size()) : 1; }

  /// Numeric factorisation. An Error names the first block where positive definiteness failed
  /// (or a pivot was not finite); failed_block() gives it.
  Status factorize();
  int failed_block() const { return failed_block_; }
  /// Solves H X = rhs with the current factor (each column of rhs a right-hand side).
  Eigen::MatrixXd solve(const Eigen::MatrixXd& rhs) const;

  /// Number of scalar nonzeros of L (its lower triangle, diagonal blocks counted in full).
  double factor_nonzeros() const;

 private:
  int n_;
  int failed_block_ = -1;
  std::vector<int> order_;  // order_[k]: the block eliminated k-th
  std::vector<int> pinv_;   // pinv_[b]: where block b is eliminated
  // H, upper triangle of P H Pᵀ by column k: the diagonal block diag_[k] (full), then the
  // off-diagonal blocks a_[a_start_[k] ..) with rows a_row_ (< k).
  std::vector<Block> diag_;
  std::vector<int> a_start_, a_row_;
  std::vector<Block> a_;
  // L by column i (rows below the diagonal, increasing): l_start_[i] .. l_start_[i + 1] into
  // l_row_ / l_; the inverse of each diagonal block in l_diag_inv_.
  std::vector<int> l_start_, l_row_;
  std::vector<Block> l_, l_diag_inv_;
  // Row k's pattern of L, in an order where every column comes after those it depends on:
  // r_start_[k] .. r_start_[k + 1] into r_col_ (the column) and r_pos_ (the entry of l_).
  std::vector<int> r_start_, r_col_, r_pos_;
  std::vector<int> parent_;  // the elimination tree
  std::vector<double> row_work_;
  // The threads' rows (each ascending) and the rows after them; empty bins_: one thread.
  std::vector<std::vector<int>> bins_;
  std::vector<int> top_;
  mutable std::vector<Block> work_;

  bool factor_row(int k);  // false: row k's pivot block is not positive definite
};

extern template class FixedBlockCholesky<2>;
extern template class FixedBlockCholesky<3>;
extern template class FixedBlockCholesky<6>;

}  // namespace atnet::graph
