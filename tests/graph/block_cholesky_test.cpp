#include "atnet/graph/block_cholesky.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "atnet/monte_carlo.hpp"
#include "support/random_normal_equations.hpp"

namespace atnet::graph {
namespace {

TEST(BlockCholesky, SolvesAndMatchesDense) {
  // A random block tridiagonal-plus-loop SPD matrix, assembled block by block.
  const int B = 3, n = 40;
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i + 1 < n; ++i) pairs.push_back({i, i + 1});
  pairs.push_back({n - 1, 0});
  pairs.push_back({5, 20});
  pairs.push_back({20, 5});  // duplicates are fine
  BlockCholesky c(B, n, pairs);
  Rng rng(1);
  Eigen::MatrixXd dense = Eigen::MatrixXd::Zero(B * n, B * n);
  test::add_random_normal_equations(c, B, pairs, 0.5, rng, dense);
  EXPECT_LT((c.dense() - dense).norm(), 1e-12 * dense.norm());
  ASSERT_TRUE(c.factorize().ok());
  Eigen::VectorXd rhs(B * n);
  for (int k = 0; k < B * n; ++k) rhs(k) = rng.normal();
  const Eigen::VectorXd x = c.solve(rhs);
  EXPECT_LT((dense * x - rhs).norm(), 1e-10 * rhs.norm());
}

TEST(BlockCholesky, ReportsTheFailingBlock) {
  BlockCholesky c(2, 3, {{0, 1}, {1, 2}});
  for (int k = 0; k < 6; ++k) c.add_diagonal(k, k == 3 ? -1.0 : 1.0);
  const Status s = c.factorize();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("block 1"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace atnet::graph
