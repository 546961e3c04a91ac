// Random symmetric positive-definite block matrices for the factor tests: Σ Jᵀ J over the given
// block pairs with J = [A  B] of random normal entries on blocks (i, j), plus `shift` on the
// diagonal, assembled block by block into a factor (FixedBlockCholesky) and
// into a dense copy.
#pragma once

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "atnet/monte_carlo.hpp"

namespace atnet::test {

template <class Factor>
void add_random_normal_equations(Factor& c, int b, const std::vector<std::pair<int, int>>& pairs,
                                 double shift, Rng& rng, Eigen::MatrixXd& dense) {
  auto random_block = [&]() {
    Eigen::MatrixXd M(b, b);
    for (int r = 0; r < b; ++r)
      for (int s = 0; s < b; ++s) M(r, s) = rng.normal();
    return M;
  };
  for (auto [i, j] : pairs) {
    const Eigen::MatrixXd A = random_block(), Bm = random_block();
    c.add(c.slot(i, i), A.transpose() * A);
    c.add(c.slot(j, j), Bm.transpose() * Bm);
    c.add(c.slot(i, j), A.transpose() * Bm);
    dense.block(b * i, b * i, b, b) += A.transpose() * A;
    dense.block(b * j, b * j, b, b) += Bm.transpose() * Bm;
    dense.block(b * i, b * j, b, b) += A.transpose() * Bm;
    dense.block(b * j, b * i, b, b) += Bm.transpose() * A;
  }
  for (int k = 0; k < dense.rows(); ++k) {
    c.add_diagonal(k, shift);
    dense(k, k) += shift;
  }
}

}  // namespace atnet::test
