#include "factor/fixed_block_cholesky.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <string>

#include "atnet/monte_carlo.hpp"
#include "support/random_normal_equations.hpp"

namespace atnet::graph {
namespace {

// A random SPD block matrix on a random pose-graph-like pattern (a chain plus loop closures),
// assembled as Σ Jᵀ J block by block into the factor and into a dense copy.
template <int B>
struct Problem {
  int n;
  std::vector<std::pair<int, int>> pairs;
  Eigen::MatrixXd dense;

  // rooms > 1: that many chains with their own loop closures, joined by one pair each to the
  // last block (an elimination tree with that many large subtrees).
  Problem(int blocks, int loops, Rng& rng, int rooms = 1)
      : n(blocks), dense(Eigen::MatrixXd::Zero(B * n, B * n)) {
    const int size = n / rooms;
    for (int r = 0; r < rooms; ++r) {
      const int first = r * size, last = r + 1 == rooms ? n - 1 : first + size - 1;
      for (int i = first; i < last; ++i) pairs.push_back({i, i + 1});
      for (int l = 0; l < loops / rooms; ++l) {
        const int i = first + static_cast<int>(rng.uniform() * (last - first + 1)),
                  j = first + static_cast<int>(rng.uniform() * (last - first + 1));
        if (i != j) pairs.push_back({j, i});
      }
      if (last != n - 1) pairs.push_back({last, n - 1});
    }
  }
  void assemble(FixedBlockCholesky<B>& c, Rng& rng) {
    test::add_random_normal_equations(c, B, pairs, 0.1, rng, dense);
  }
};

template <int B>
void solves_like_dense(int blocks, int loops, std::uint64_t seed) {
  Rng rng(seed);
  Problem<B> p(blocks, loops, rng);
  FixedBlockCholesky<B> c(B, p.n, p.pairs);
  p.assemble(c, rng);
  for (int k = 0; k < B * p.n; ++k) EXPECT_DOUBLE_EQ(c.diagonal(k), p.dense(k, k));
  ASSERT_TRUE(c.factorize().ok());
  Eigen::MatrixXd rhs(B * p.n, 3);
  for (int r = 0; r < rhs.rows(); ++r)
    for (int s = 0; s < 3; ++s) rhs(r, s) = rng.normal();
  const Eigen::MatrixXd x = c.solve(rhs);
  const Eigen::MatrixXd expected = p.dense.ldlt().solve(rhs);
  EXPECT_LT((x - expected).norm(), 1e-9 * expected.norm()) << "B " << B << " n " << blocks;
  EXPECT_LT((p.dense * x - rhs).norm(), 1e-10 * rhs.norm());
  // The factor is no denser than the dense lower triangle, and at least as dense as H's.
  EXPECT_LE(c.factor_nonzeros(), 0.5 * B * p.n * (B * p.n + 1) + 1e-9);
  EXPECT_GE(c.factor_nonzeros(), static_cast<double>(B * p.n));
  // Refactoring new values on the same pattern.
  c.set_zero();
  p.dense.setZero();
  p.assemble(c, rng);
  ASSERT_TRUE(c.factorize().ok());
  EXPECT_LT((p.dense * c.solve(rhs) - rhs).norm(), 1e-10 * rhs.norm());
}

TEST(FixedBlockCholesky, SolvesLikeDenseOnRandomPatterns) {
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    solves_like_dense<2>(1 + 13 * seed, static_cast<int>(3 * seed), seed);
    solves_like_dense<3>(60, static_cast<int>(10 * seed), seed);
    solves_like_dense<6>(25, static_cast<int>(4 * seed), seed);
  }
}

// Two threads (disjoint subtrees of the elimination tree) give bitwise the factor of one.
template <int B>
void threads_change_nothing(int blocks, int loops, std::uint64_t seed) {
  Rng rng(seed), rng2(seed);
  Problem<B> p(blocks, loops, rng, 2), q(blocks, loops, rng2, 2);
  FixedBlockCholesky<B> one(B, p.n, p.pairs), two(B, q.n, q.pairs);
  two.set_threads(2, /*min_work=*/0.0);
  EXPECT_EQ(two.threads(), 2);
  p.assemble(one, rng);
  q.assemble(two, rng2);
  ASSERT_TRUE(one.factorize().ok());
  ASSERT_TRUE(two.factorize().ok());
  const Eigen::VectorXd rhs = Eigen::VectorXd::LinSpaced(B * p.n, -1.0, 1.0);
  const Eigen::VectorXd x1 = one.solve(rhs), x2 = two.solve(rhs);
  EXPECT_EQ((x1 - x2).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_LT((p.dense * x2 - rhs).norm(), 1e-10 * rhs.norm());
  // The failing block is the one a single thread reports, wherever it sits in the tree.
  for (int bad : {0, blocks / 3, blocks - 1}) {
    one.add_diagonal(B * bad, -1e6);
    two.add_diagonal(B * bad, -1e6);
    EXPECT_FALSE(one.factorize().ok());
    EXPECT_FALSE(two.factorize().ok());
    EXPECT_EQ(one.failed_block(), two.failed_block());
    one.add_diagonal(B * bad, 1e6);
    two.add_diagonal(B * bad, 1e6);
  }
  // Several failing blocks at once, often in different subtrees (so each thread meets its own):
  // the report is the bad block eliminated first (its place read from the pattern's order), as
  // one thread reports it. Afterwards both factor again, bitwise alike.
  Rng pick(seed + 100);
  for (int trial = 0; trial < 12; ++trial) {
    std::vector<int> bad;
    const int count = 2 + trial % 3;
    while (static_cast<int>(bad.size()) < count) {
      const int b = static_cast<int>(pick.uniform() * blocks) % blocks;
      if (std::find(bad.begin(), bad.end(), b) == bad.end()) bad.push_back(b);
    }
    for (int b : bad) one.add_diagonal(B * b, -1e6), two.add_diagonal(B * b, -1e6);
    EXPECT_FALSE(one.factorize().ok());
    EXPECT_FALSE(two.factorize().ok());
    EXPECT_EQ(one.failed_block(), two.failed_block()) << "trial " << trial;
    const auto& order = two.pattern()->order;
    int first = -1;
    for (int b : order)
      if (std::find(bad.begin(), bad.end(), b) != bad.end()) {
        first = b;
        break;
      }
    EXPECT_EQ(two.failed_block(), first) << "trial " << trial;
    for (int b : bad) one.add_diagonal(B * b, 1e6), two.add_diagonal(B * b, 1e6);
  }
  ASSERT_TRUE(one.factorize().ok());
  ASSERT_TRUE(two.factorize().ok());
  EXPECT_EQ((one.solve(rhs) - two.solve(rhs)).cwiseAbs().maxCoeff(), 0.0);
}

TEST(FixedBlockCholesky, TwoThreadsGiveBitwiseTheFactorOfOne) {
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    threads_change_nothing<3>(300, 60, seed);
    threads_change_nothing<6>(120, 30, seed);
  }
  // Too little work: one thread.
  FixedBlockCholesky<3> small(3, 4, {{0, 1}, {1, 2}, {2, 3}});
  small.set_threads(2);
  EXPECT_EQ(small.threads(), 1);
}

TEST(FixedBlockCholesky, ReadsOnlyTheUpperTriangleOfDiagonalBlocks) {
  FixedBlockCholesky<3> c(3, 2, {{0, 1}});
  Eigen::Matrix3d M = 4.0 * Eigen::Matrix3d::Identity();
  M(0, 1) = 1.0;
  M(1, 0) = -100.0;  // ignored
  c.add(c.slot(0, 0), M);
  c.add(c.slot(1, 1), 4.0 * Eigen::Matrix3d::Identity());
  ASSERT_TRUE(c.factorize().ok());
  Eigen::MatrixXd H = Eigen::MatrixXd::Identity(6, 6) * 4.0;
  H(0, 1) = H(1, 0) = 1.0;
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(6, 1.0, 6.0);
  EXPECT_LT((H * c.solve(b) - b).norm(), 1e-12);
}

TEST(FixedBlockCholesky, ReportsTheFailingBlockByItsOwnIndex) {
  // A star: AMD eliminates the leaves first, so the elimination order differs from the index.
  const int n = 8;
  std::vector<std::pair<int, int>> pairs;
  for (int i = 1; i < n; ++i) pairs.push_back({0, i});
  for (int bad : {0, 3, 7}) {
    FixedBlockCholesky<2> c(2, n, pairs);
    for (int k = 0; k < 2 * n; ++k) c.add_diagonal(k, k / 2 == bad ? -1.0 : 1.0);
    const Status s = c.factorize();
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(c.failed_block(), bad);
    EXPECT_NE(s.message().find("block " + std::to_string(bad)), std::string::npos) << s.message();
  }
}

TEST(FixedBlockCholesky, NotFiniteValuesFailInsteadOfSolving) {
  FixedBlockCholesky<3> c(3, 3, {{0, 1}, {1, 2}});
  for (int k = 0; k < 9; ++k) c.add_diagonal(k, 1.0);
  c.add(c.slot(1, 2), Eigen::Matrix3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  EXPECT_FALSE(c.factorize().ok());
  EXPECT_GE(c.failed_block(), 0);
}

TEST(FixedBlockCholesky, RejectsBlocksOutsideThePattern) {
  FixedBlockCholesky<2> c(2, 3, {{0, 1}});
  EXPECT_THROW((void)c.slot(0, 2), std::logic_error);
  EXPECT_THROW((void)c.slot(0, 3), std::logic_error);
  EXPECT_THROW(FixedBlockCholesky<2>(3, 3, {{0, 1}}), std::logic_error);
}

}  // namespace
}  // namespace atnet::graph
