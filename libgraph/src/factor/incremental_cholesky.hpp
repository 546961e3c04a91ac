/// @file
/// @brief The recursive estimator's factor: H = L Lᵀ of a block-sparse symmetric positive-definite
/// matrix (blocks of 2, 3 or 6), kept up to date as the map grows instead of refactored.
///
/// L is stored by block column in elimination order, each column's rows in a list that grows
/// where a modification fills it in. A new frame's block is eliminated after all others
/// (append_block). A rank update H + C Cᵀ, C with rows at one or two blocks, runs up the
/// elimination tree from the first of them: at each column k on the path, one orthogonal
/// transformation Q_k (one Householder reflection per row of the pivot block, each mixing one
/// column of L with the r columns of the update) gives [L_kk  w_k] Q_k = [L'_kk  0] and is applied
/// to every row block [L_ik  w_i] of the column, leaving the update w'_i for the columns above.
/// The forward solution y = L⁻¹ b of the normal equations' right-hand side is carried by the same
/// transformations ([y_k  z] Q_k), so a change of b by C z costs nothing more. Solutions are back-
/// substitutions along one block's path (a frame's current estimate) or over all blocks, and the
/// joint blocks of H⁻¹ at a few blocks are forward solves along the union of their paths.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <utility>
#include <vector>

#include "atnet/expected.hpp"

namespace atnet::graph {

class IncrementalCholesky {
 public:
  /// An empty factor (no blocks) of blocks of `block_size` (2, 3 or 6).
  static std::unique_ptr<IncrementalCholesky> make(int block_size);
  virtual ~IncrementalCholesky() = default;

  virtual int block_size() const = 0;
  /// Blocks so far (frames' blocks are numbered by the caller 0, 1, … in the order they came).
  virtual int blocks() const = 0;

  // ---- building from scratch ----------------------------------------------------------------
  /// Starts over with H = 0 and b = 0 on `blocks` blocks whose off-diagonal blocks are `pairs`
  /// (either order, duplicates allowed), eliminated in `order` (order[k]: the k-th block
  /// eliminated; a permutation of 0 .. blocks − 1).
  virtual void begin(int blocks, const std::vector<std::pair<int, int>>& pairs,
                     const std::vector<int>& order) = 0;
  /// One least-squares term ‖Jᵢ δᵢ + Jⱼ δⱼ + e‖²_W: H += Jᵀ W J and b −= Jᵀ W e over blocks i and
  /// j (−1: a fixed frame, no block), so that H δ = b gives the Gauss-Newton step.
  virtual void add_term(int i, int j, const Eigen::MatrixXd& Ji, const Eigen::MatrixXd& Jj,
                        const Eigen::MatrixXd& W, const Eigen::VectorXd& e) = 0;
  /// Factors what begin() and add_term() assembled. An Error names the first block (in
  /// elimination order; failed_block()) whose pivot is not positive definite.
  virtual Status factorize() = 0;
  virtual int failed_block() const = 0;
  /// Threads for factorize() (FixedBlockCholesky::set_threads: the factor is bitwise the same
  /// for every count).
  virtual void set_threads(int threads) = 0;
  /// Starts over as begin() but with the factor of H = 0 at hand (L = 0), for H to be built by
  /// update() alone: an orthogonal factorisation of the terms themselves, which never forms H,
  /// for normal equations too ill-conditioned for factorize() (their condition number is the
  /// square of L's). The pivots are zero until updates make them positive: update()'s with
  /// `check` false, then check_pivots().
  virtual void begin_by_updates(int blocks, const std::vector<int>& order) = 0;
  /// An Error naming the first block (failed_block()) whose pivot is not positive and finite.
  virtual Status check_pivots() = 0;
  /// Whether the factor was last built by updates alone (begin_by_updates): its normal
  /// equations did not factor, so a part of them (begin_part) is not to be formed either.
  virtual bool built_by_updates() const = 0;

  // ---- modifying ----------------------------------------------------------------------------
  /// A new block, numbered blocks(), eliminated after all others, with no information yet: an
  /// update() must give it some before anything is solved.
  virtual void append_block() = 0;
  /// H += C Cᵀ and b += C z, where C has rows at blocks i and j only (Ci, Cj: block_size × r,
  /// r ≤ block_size; j = −1 for one block). With `check`, an Error if a pivot of L on the
  /// update's path ends up not positive and finite; the factor is then not to be used.
  virtual Status update(int i, const Eigen::MatrixXd& Ci, int j, const Eigen::MatrixXd& Cj,
                        const Eigen::VectorXd& z, bool check = true) = 0;

  // ---- re-linearising part of the map --------------------------------------------------------
  /// Starts recomputing part of the factor in its current order (no new ordering or pattern):
  /// the set A of the columns at `blocks` and every column above them in the elimination tree.
  /// A is closed upward, so the columns outside it (and their part of the forward solution) stay
  /// exact when H and b change within A only: a re-linearisation of some frames, every term of
  /// which has all its blocks in A when `blocks` holds the blocks of those terms. Returns A's
  /// blocks. H_AA and b_A are then assembled by add_term() from every term with a block in A (only
  /// its entries within A count), and factorize_part() takes off the columns outside A and factors
  /// A: the factor of the new H and b in the same order, up to round-off, at the cost of A's
  /// columns and of the outside columns' rows in A.
  virtual std::vector<int> begin_part(const std::vector<int>& blocks) = 0;
  /// The block products factorize_part() would take after begin_part(blocks) (the factor
  /// unchanged), and the ones of the whole factor in its order: what a part costs against a
  /// refactorisation.
  virtual double part_products(const std::vector<int>& blocks) const = 0;
  virtual double products() const = 0;
  /// An Error (failed_block()) at the first pivot of A that is not positive definite; the factor
  /// is then not to be used.
  virtual Status factorize_part() = 0;

  // ---- solving ------------------------------------------------------------------------------
  /// Block `b` of the solution of H x = b, by back-substitution along its path only.
  virtual Eigen::VectorXd solution_block(int b) const = 0;
  /// The whole solution, block after block in their numbering.
  virtual Eigen::VectorXd solution() const = 0;
  /// The blocks of H⁻¹ at the given blocks, in the order given (a square matrix of
  /// block_size · blocks.size()).
  virtual Eigen::MatrixXd inverse_blocks(const std::vector<int>& blocks) const = 0;
  /// Scalar nonzeros of L (diagonal blocks' lower triangles and whole blocks below).
  virtual double nonzeros() const = 0;
  /// L Lᵀ and b (block order), dense: for tests.
  virtual Eigen::MatrixXd dense_product() const = 0;
  virtual Eigen::VectorXd right_hand_side() const = 0;

  /// Test seam (process-wide, for tests of what fails inside a factorisation or an update):
  /// after `calls` more successful calls of factorize(), factorize_part() or update() on any
  /// factor, the next one does its work and then returns an Error, leaving the factor as a
  /// failure midway would. −1 (the default) turns it off; it turns itself off once used.
  static void fail_after_for_testing(int calls);
};

}  // namespace atnet::graph
