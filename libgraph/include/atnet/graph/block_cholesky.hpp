/// @file
/// @brief A symmetric positive-definite block-sparse matrix with a fixed pattern, factored by
/// CHOLMOD (supernodal, fill-reducing ordering computed once and reused for every refactoring).
///
/// The estimators and the marginals use FixedBlockCholesky; this class gives the AMD orderings
/// they are analysed in (amd_order). Only the upper triangle is stored (CHOLMOD stype = 1).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <utility>
#include <vector>

#include "atnet/expected.hpp"

namespace atnet::graph {

class BlockCholesky {
 public:
  /// `pairs` lists the off-diagonal blocks (i ≠ j, either order, duplicates allowed) of a matrix
  /// of `blocks` × `blocks` blocks of size `block_size`; diagonal blocks always exist. AMD
  /// chooses the elimination order.
  BlockCholesky(int block_size, int blocks, const std::vector<std::pair<int, int>>& pairs);

  /// A fill-reducing (AMD) elimination order of the blocks of this pattern (order[k] is the k-th
  /// block eliminated); the blocks in `last` are constrained to come after all others (CAMD).
  static std::vector<int> amd_order(int blocks, const std::vector<std::pair<int, int>>& pairs,
                                    const std::vector<int>& last = {});
  ~BlockCholesky();
  BlockCholesky(const BlockCholesky&) = delete;
  BlockCholesky& operator=(const BlockCholesky&) = delete;

  int block_size() const { return b_; }
  int blocks() const { return n_; }
  int dimension() const { return b_ * n_; }

  /// Where block (i, j) lives; computed once per AT, then used every iteration.
  struct Slot {
    int column = 0;   // block column (the larger of i, j)
    int offset = -1;  // index among the column's off-diagonal blocks, −1 for the diagonal
    bool transposed = false;
  };
  Slot slot(int i, int j) const;

  void set_zero();
  /// H(i, j) += M (B×B); for a diagonal slot only the upper triangle is read.
  void add(const Slot& s, const Eigen::Ref<const Eigen::MatrixXd>& M);
  /// H(k, k) += v for scalar row k.
  void add_diagonal(int k, double v);
  double diagonal(int k) const;

  /// Numeric factorisation (the symbolic one is done at construction). An Error names the first
  /// block (row / block_size) where positive definiteness failed.
  Status factorize();
  /// The block where the last factorize() failed (−1 after a success).
  int failed_block() const { return failed_block_; }
  /// Solves H X = rhs with the current factor (each column of rhs a right-hand side).
  Eigen::MatrixXd solve(const Eigen::MatrixXd& rhs) const;

  /// The factor as a simplicial L Lᵀ of P H Pᵀ (converted on first call; a later factorize()
  /// works again but converts back). Column-compressed, lower triangle, diagonal first.
  struct Factor {
    int n = 0;
    const int* p = nullptr;     // column starts (n + 1)
    const int* i = nullptr;     // row indices
    const double* x = nullptr;  // values
    const int* perm = nullptr;  // P: row k of the factor is row perm[k] of H
  };
  Factor simplicial_factor();

  /// Number of nonzeros of the factor (supernodal or simplicial).
  double factor_nonzeros() const;

  /// The upper triangle as a dense matrix (tests only).
  Eigen::MatrixXd dense() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int b_, n_;
  int failed_block_ = -1;
};

}  // namespace atnet::graph
