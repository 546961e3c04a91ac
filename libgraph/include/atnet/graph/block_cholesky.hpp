/// @file
/// @brief A symmetric positive-definite block-sparse matrix with a fixed pattern, factored by
/// CHOLMOD (supernodal, fill-reducing ordering computed once and reused for every refactoring).
///
/// The estimators assemble their normal equations H δ = −g into it block by block; the marginals
/// read its factor. Only the upper triangle is stored (CHOLMOD stype = 1).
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
  /// of `blocks` × `blocks` blocks of size `block_size`; diagonal blocks always exist. `order`,
  /// if not empty, is the elimination order of the blocks (order[k] is the k-th block eliminated;
  /// a permutation of 0..blocks−1), used as given; otherwise AMD chooses one. A supernodal
  /// factor is fastest to compute; a simplicial L D Lᵀ one is smaller (no amalgamated zeros) and
  /// is what the modifications below work on.
  enum class FactorKind { kSupernodal, kSimplicialLdl };
  BlockCholesky(int block_size, int blocks, const std::vector<std::pair<int, int>>& pairs,
                const std::vector<int>& order = {}, FactorKind kind = FactorKind::kSupernodal);

  /// A fill-reducing (AMD) elimination order of the blocks of this pattern, as for `order`;
  /// the blocks in `last` are constrained to come after all others (CAMD).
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

  // ---- modifying the factor (the recursive estimator) -------------------------------------
  // After factorize(), the factor can be converted to a simplicial L D Lᵀ and modified in place;
  // from then on it is the factor of a matrix that differs from the stored one (the stored
  // values are not updated). Positions are the factor's (permuted) scalar rows: position(r) is
  // where row r of H sits.

  /// Converts the numeric factor to simplicial L D Lᵀ (unit L, D on L's diagonal), unpacked so
  /// columns can grow.
  Status to_ldl();
  int position(int row) const;
  /// Starts keeping the forward solution y = L⁻¹ P b (unit L) of a right-hand side b (H's row
  /// order) up to date through the modifications below, which then take b's changes.
  void start_forward(const Eigen::VectorXd& b);
  /// y, by position (valid after start_forward).
  const double* forward() const;
  /// The solution of H x = b from the kept forward solution: x = Pᵀ L⁻ᵀ D⁻¹ y (H's row order).
  Eigen::VectorXd back_solve() const;
  /// Adds row and column `k` (a position whose row and column of L are still the identity's)
  /// with the entries `rows` (positions ≤ k) and `values` of the new matrix's column k; `bk` is
  /// the new entry k of b (positions).
  Status add_row(int k, const std::vector<int>& rows, const std::vector<double>& values,
                 double bk = 0.0);
  /// L D Lᵀ + C Cᵀ (update) or − C Cᵀ (downdate); C's columns are lists of (position, value),
  /// each in increasing position. `db` lists changes of b (positions) on the rows C touches.
  using SparseColumn = std::vector<std::pair<int, double>>;
  Status update(const std::vector<SparseColumn>& C, bool downdate = false,
                const SparseColumn& db = {});
  /// The simplicial L D Lᵀ factor: column j holds D_j first, then the rows below, increasing.
  struct LdlView {
    int n = 0;
    const int* p = nullptr;
    const int* nz = nullptr;
    const int* i = nullptr;
    const double* x = nullptr;
  };
  LdlView ldl() const;
  /// The upper triangle as a dense matrix (tests only).
  Eigen::MatrixXd dense() const;

  /// Test seam (process-wide, for tests of what fails inside CHOLMOD): after `calls` more
  /// successful calls of factorize(), to_ldl(), add_row() or update() on any BlockCholesky, the
  /// next one does its work and then returns an Error, leaving the factor modified as a failure
  /// midway through CHOLMOD would. −1 (the default) turns it off; it turns itself off once used.
  static void fail_after_for_testing(int calls);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int b_, n_;
  int failed_block_ = -1;
};

}  // namespace atnet::graph
