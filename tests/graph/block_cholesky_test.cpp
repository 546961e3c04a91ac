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

// Modifying the L D Lᵀ factor in place — row additions for new blocks, low-rank updates and
// downdates — against a dense factorisation of the matrix built alongside, and the kept forward
// solution against a dense solve.
TEST(BlockCholesky, RowAdditionsAndUpdatesMatchDense) {
  const int B = 3, n = 12;
  Rng rng(4);
  auto rand_mat = [&](int r, int c) {
    Eigen::MatrixXd M(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j) M(i, j) = rng.normal();
    return M;
  };
  // Start: every block a placeholder identity, given order 0..n−1 (new blocks go last).
  std::vector<int> order(n);
  for (int k = 0; k < n; ++k) order[k] = k;
  BlockCholesky c(B, n, {}, order, BlockCholesky::FactorKind::kSimplicialLdl);
  for (int k = 0; k < B * n; ++k) c.add_diagonal(k, 1.0);
  ASSERT_TRUE(c.factorize().ok());
  ASSERT_TRUE(c.to_ldl().ok());
  Eigen::MatrixXd H = Eigen::MatrixXd::Identity(B * n, B * n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(B * n);
  c.start_forward(b);
  auto pos = [&](int block, int r) { return c.position(B * block + r); };
  int blocks = 0;
  auto check = [&](const char* what) {
    const Eigen::VectorXd x = H.ldlt().solve(b);
    const Eigen::VectorXd got = c.back_solve();
    EXPECT_LT((got - x).norm(), 1e-9 * (1.0 + x.norm())) << what << " at " << blocks;
    // The factor's L D Lᵀ equals P H Pᵀ.
    const auto L = c.ldl();
    Eigen::MatrixXd Lm = Eigen::MatrixXd::Identity(L.n, L.n), D = Eigen::MatrixXd::Zero(L.n, L.n);
    for (int j = 0; j < L.n; ++j) {
      D(j, j) = L.x[L.p[j]];
      for (int q = L.p[j] + 1; q < L.p[j] + L.nz[j]; ++q) Lm(L.i[q], j) = L.x[q];
    }
    Eigen::MatrixXd PHP(L.n, L.n);
    for (int r = 0; r < L.n; ++r)
      for (int s2 = 0; s2 < L.n; ++s2) PHP(c.position(r), c.position(s2)) = H(r, s2);
    EXPECT_LT((Lm * D * Lm.transpose() - PHP).norm(), 1e-9 * PHP.norm()) << what;
  };
  for (; blocks < n;) {
    const int nb = blocks;  // the new block, attached to the previous one
    Eigen::MatrixXd Hnn = Eigen::MatrixXd::Identity(B, B) * 2.0 + 0.1 * rand_mat(B, B);
    Hnn = Hnn * Hnn.transpose();
    Hnn(0, 1) = Hnn(1, 0) = 0.0;  // explicit zeros are fine
    Eigen::MatrixXd Hon = nb > 0 ? Eigen::MatrixXd(0.3 * rand_mat(B, B)) : Eigen::MatrixXd();
    const Eigen::VectorXd bn = rand_mat(B, 1);
    for (int r = 0; r < B; ++r) {
      std::vector<int> rows;
      std::vector<double> vals;
      if (nb > 0)
        for (int q = 0; q < B; ++q) {
          rows.push_back(pos(nb - 1, q));
          vals.push_back(Hon(q, r));
        }
      for (int q = 0; q <= r; ++q) {
        rows.push_back(pos(nb, q));
        vals.push_back(Hnn(q, r));
      }
      ASSERT_TRUE(c.add_row(pos(nb, r), rows, vals, bn(r)).ok());
    }
    H.block(B * nb, B * nb, B, B) = Hnn;
    if (nb > 0) {
      H.block(B * (nb - 1), B * nb, B, B) = Hon;
      H.block(B * nb, B * (nb - 1), B, B) = Hon.transpose();
    }
    b.segment(B * nb, B) = bn;
    ++blocks;
    check("row addition");
    if (blocks >= 3) {  // a loop closure between the new block and an old one: rank-2 update
      const int i = static_cast<int>(rng.uniform() * (blocks - 1));
      const Eigen::MatrixXd Ci = rand_mat(B, 2), Cj = rand_mat(B, 2);
      std::vector<BlockCholesky::SparseColumn> C(2);
      BlockCholesky::SparseColumn db;
      const Eigen::VectorXd dbi = rand_mat(B, 1);
      for (int col = 0; col < 2; ++col) {
        std::vector<std::pair<int, double>> e;
        for (int r = 0; r < B; ++r) e.push_back({pos(i, r), Ci(r, col)});
        for (int r = 0; r < B; ++r) e.push_back({pos(nb, r), Cj(r, col)});
        std::sort(e.begin(), e.end());
        C[col] = e;
      }
      for (int r = 0; r < B; ++r) db.push_back({pos(i, r), dbi(r)});
      ASSERT_TRUE(c.update(C, false, db).ok());
      Eigen::MatrixXd Cd = Eigen::MatrixXd::Zero(B * n, 2);
      Cd.middleRows(B * i, B) = Ci;
      Cd.middleRows(B * nb, B) = Cj;
      H += Cd * Cd.transpose();
      b.segment(B * i, B) += dbi;
      check("update");
      // ... and its removal (a downdate) brings the previous matrix back.
      ASSERT_TRUE(c.update(C, /*downdate=*/true).ok());
      H -= Cd * Cd.transpose();
      check("downdate");
    }
  }
}

}  // namespace
}  // namespace atnet::graph
