// Internal to libgraph: blocks of H⁻¹ from H's block Cholesky factor (FixedBlockCholesky,
// P H Pᵀ = L Lᵀ), never inverting densely — the batch marginals' arithmetic.
// - Any block (H⁻¹)_uv from forward solves along elimination-tree paths: with Ŵ_u = L⁻¹ E_u,
//   (H⁻¹)_uv = Σ_j Ŵ_u[j]ᵀ Ŵ_v[j] over the paths' common part (path_solve.hpp). A block's
//   solves are kept in a caller's cache, so many pairs sharing frames solve each frame once.
// - The inverse subset: Takahashi's recursion Z = H⁻¹ on L's block pattern (every diagonal block
//   and every pair L couples), column by column from the root, in block products:
//   for column k with blocks R below, Y = L_Rk L_kk⁻¹, Z_Rk = −Z_RR Y and
//   Z_kk = L_kk⁻ᵀ L_kk⁻¹ − Z_Rkᵀ Y (Z_RR is on the pattern: R is a clique of the filled graph).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <unordered_map>
#include <vector>

#include "factor/fixed_block_cholesky.hpp"

namespace atnet::graph::detail {

class FactorInverse {
 public:
  /// One block's solves: Ŵ = L⁻¹ E on the path from its column to the root, K × K per column
  /// of the path (column-major, one after another).
  struct Solved {
    std::vector<int> path;
    std::vector<double> w;
  };
  /// A caller's: the blocks' solves, and the scratch they are computed in (so that callers
  /// with caches of their own may ask for blocks at the same time).
  struct Cache {
    std::unordered_map<int, Solved> solved;
    std::vector<char> mark;
    std::vector<double> wide;
  };

  /// Takes over a factored matrix.
  template <int K>
  static std::unique_ptr<FactorInverse> of(FixedBlockCholesky<K> factored);
  virtual ~FactorInverse() = default;

  virtual int block_size() const = 0;
  /// (H⁻¹)_uv for H's blocks u and v (block_size() square): from the inverse subset when it has
  /// been computed and holds the pair, else from solves (cached in `cache`).
  virtual Eigen::MatrixXd block(int u, int v, Cache& cache) const = 0;
  /// Runs Takahashi's recursion (once; not while blocks are being asked for).
  virtual void compute_subset() = 0;
  virtual bool has_subset() const = 0;
  virtual double factor_nonzeros() const = 0;
};

}  // namespace atnet::graph::detail
