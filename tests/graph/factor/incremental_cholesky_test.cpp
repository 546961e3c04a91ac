#include "factor/incremental_cholesky.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <numeric>
#include <random>

namespace atnet::graph {
namespace {

// A random walk of blocks of size K with loop closures, built three ways at once: a dense H and
// b (the independent source), the factor built from scratch by begin/add_term/factorize, and
// the factor grown by append_block and rank updates (r ≤ K columns, as a polar sensing's 2 in
// a 3-block map). After every step the grown factor's L Lᵀ, right-hand side, solutions (by
// path and whole) and joint inverse blocks are compared with dense ones.
template <int K>
void grows_as_the_dense_matrix(int r_loop) {
  std::mt19937 rng(17 + K + r_loop);
  std::normal_distribution<double> normal;
  auto random = [&](int rows, int cols) {
    Eigen::MatrixXd M(rows, cols);
    for (int i = 0; i < rows; ++i)
      for (int j = 0; j < cols; ++j) M(i, j) = normal(rng);
    return M;
  };
  const int n = 14;
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(K * n, K * n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(K * n);
  auto grown = IncrementalCholesky::make(K);
  ASSERT_EQ(grown->block_size(), K);
  grown->begin(0, {}, {});
  ASSERT_TRUE(grown->factorize().ok());
  struct Term {
    int i, j;
    Eigen::MatrixXd Ji, Jj, W;
    Eigen::VectorXd e;
  };
  std::vector<Term> terms;
  // H += Jᵀ W J, b −= Jᵀ W e in the dense copy ...
  auto add_dense = [&](const Term& t) {
    const int m = static_cast<int>(t.e.size());
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(m, K * n);
    if (t.i >= 0) J.middleCols(K * t.i, K) = t.Ji;
    J.middleCols(K * t.j, K) = t.Jj;
    H += J.transpose() * t.W * J;
    b -= J.transpose() * t.W * t.e;
  };
  // ... and C = Jᵀ U, z = −Uᵀ e for the update.
  auto take = [&](const Term& t) {
    add_dense(t);
    const Eigen::MatrixXd U = t.W.llt().matrixL();
    terms.push_back(t);
    return grown->update(t.i, t.i >= 0 ? Eigen::MatrixXd(t.Ji.transpose() * U) : Eigen::MatrixXd(),
                         t.j, t.Jj.transpose() * U, -U.transpose() * t.e);
  };
  // The fill statistic against a symbolic elimination of the terms' block pattern in the grown
  // factor's order (each new block last: 0, 1, 2, …): L's nonzero blocks below the diagonal are
  // H's, plus, for each eliminated block, every pair of its later neighbours joined.
  auto symbolic_nonzeros = [&](int blocks, const std::vector<int>& order) {
    std::vector<int> place(blocks);
    for (int k = 0; k < blocks; ++k) place[order[k]] = k;
    std::vector<std::vector<char>> nz(blocks, std::vector<char>(blocks, 0));
    for (const auto& t : terms)
      if (t.i >= 0 && t.i < blocks && t.j < blocks && t.i != t.j)
        nz[place[t.i]][place[t.j]] = nz[place[t.j]][place[t.i]] = 1;
    double below = 0;
    for (int k = 0; k < blocks; ++k)
      for (int i = k + 1; i < blocks; ++i) {
        if (!nz[i][k]) continue;
        ++below;
        for (int j = k + 1; j < blocks; ++j)
          if (nz[j][k]) nz[i][j] = nz[j][i] = 1;
      }
    return blocks * K * (K + 1) / 2.0 + below * K * K;
  };
  auto natural = [](int blocks) {
    std::vector<int> o(blocks);
    std::iota(o.begin(), o.end(), 0);
    return o;
  };
  auto check = [&](int blocks, const char* what) {
    EXPECT_EQ(grown->nonzeros(), symbolic_nonzeros(blocks, natural(blocks))) << what << " " << blocks;
    const int d = K * blocks;
    const Eigen::MatrixXd Hd = H.topLeftCorner(d, d);
    const Eigen::VectorXd bd = b.head(d);
    const Eigen::VectorXd x = Hd.llt().solve(bd);
    const Eigen::MatrixXd inv = Hd.inverse();
    EXPECT_LT((grown->dense_product() - Hd).norm(), 1e-10 * Hd.norm()) << what << " " << blocks;
    EXPECT_LT((grown->right_hand_side() - bd).norm(), 1e-10 * (1 + bd.norm())) << what;
    EXPECT_LT((grown->solution() - x).norm(), 1e-9 * (1 + x.norm())) << what << " " << blocks;
    for (int k = 0; k < blocks; ++k)
      EXPECT_LT((grown->solution_block(k) - x.segment(K * k, K)).norm(), 1e-9 * (1 + x.norm()))
          << what << " block " << k;
    const std::vector<int> some = {blocks - 1, 0, blocks / 2};
    const Eigen::MatrixXd got = grown->inverse_blocks(some);
    for (std::size_t u = 0; u < some.size(); ++u)
      for (std::size_t v = 0; v < some.size(); ++v)
        EXPECT_LT((got.block(K * u, K * v, K, K) - inv.block(K * some[u], K * some[v], K, K)).norm(),
                  1e-9 * inv.norm())
            << what << " " << u << "," << v;
  };
  for (int blocks = 1; blocks <= n; ++blocks) {
    const int nb = blocks - 1;
    grown->append_block();
    // The new block enters through a full-rank term from the previous one (or from the fixed
    // frame, −1) ...
    Term t{nb - 1, nb, random(K, K), Eigen::MatrixXd::Identity(K, K) + 0.2 * random(K, K),
           Eigen::MatrixXd(), random(K, 1)};
    const Eigen::MatrixXd A = random(K, K);
    t.W = A * A.transpose() + K * Eigen::MatrixXd::Identity(K, K);
    ASSERT_TRUE(take(t).ok());
    check(blocks, "new block");
    // ... and, from the third on, a loop closure of rank r_loop to an older block.
    if (blocks >= 3) {
      const int old = static_cast<int>(std::uniform_int_distribution<int>(0, nb - 2)(rng));
      Term l{old, nb, random(r_loop, K), random(r_loop, K), Eigen::MatrixXd(), random(r_loop, 1)};
      const Eigen::MatrixXd B = random(r_loop, r_loop);
      l.W = B * B.transpose() + Eigen::MatrixXd::Identity(r_loop, r_loop);
      ASSERT_TRUE(take(l).ok());
      check(blocks, "loop closure");
    }
  }
  // Built from scratch (normal equations) and by updates alone (orthogonal factorisation of the
  // terms), in a given order: the same matrix and solution.
  std::vector<std::pair<int, int>> pairs;
  for (const auto& t : terms)
    if (t.i >= 0) pairs.push_back({t.i, t.j});
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end() - 1, rng);
  const Eigen::VectorXd x = H.llt().solve(b);
  auto fresh = IncrementalCholesky::make(K);
  fresh->begin(n, pairs, order);
  for (const auto& t : terms) fresh->add_term(t.i, t.j, t.Ji, t.Jj, t.W, t.e);
  ASSERT_TRUE(fresh->factorize().ok());
  EXPECT_LT((fresh->dense_product() - H).norm(), 1e-10 * H.norm());
  EXPECT_LT((fresh->solution() - x).norm(), 1e-9 * (1 + x.norm()));
  auto by_updates = IncrementalCholesky::make(K);
  by_updates->begin_by_updates(n, order);
  for (const auto& t : terms) {
    const Eigen::MatrixXd U = t.W.llt().matrixL();
    ASSERT_TRUE(by_updates
                    ->update(t.i, t.i >= 0 ? Eigen::MatrixXd(t.Ji.transpose() * U) : Eigen::MatrixXd(),
                             t.j, t.Jj.transpose() * U, -U.transpose() * t.e, false)
                    .ok());
  }
  ASSERT_TRUE(by_updates->check_pivots().ok());
  EXPECT_LT((by_updates->dense_product() - H).norm(), 1e-10 * H.norm());
  EXPECT_LT((by_updates->solution() - x).norm(), 1e-9 * (1 + x.norm()));
  EXPECT_NEAR(by_updates->nonzeros(), fresh->nonzeros(), 0.0) << "the same fill in the same order";
  EXPECT_EQ(fresh->nonzeros(), symbolic_nonzeros(n, order));

  // Re-linearising part of the map: the terms touching some blocks get new Jacobians and
  // residuals; the factor recomputes the columns above those terms' blocks only. Against the
  // dense matrix of the new terms, for the factor built from scratch (shuffled order), the one
  // grown by updates (its columns' rows filled in by them) and the one built by updates alone.
  // A factor whose terms changed while another was under test is first brought up to date by a
  // part of everything (no term changed).
  auto relinearised = [&](IncrementalCholesky& f, const std::vector<int>& moved, const char* what) {
    auto touches = [&](const Term& t) {
      return std::find(moved.begin(), moved.end(), t.j) != moved.end() ||
             (t.i >= 0 && std::find(moved.begin(), moved.end(), t.i) != moved.end());
    };
    std::vector<int> seeds;
    for (auto& t : terms) {
      if (!touches(t)) continue;
      const int m = static_cast<int>(t.e.size());
      t.Jj = random(m, K) + 2.0 * Eigen::MatrixXd::Identity(m, K);
      if (t.i >= 0) t.Ji = random(m, K);
      t.e = random(m, 1);
      seeds.push_back(t.j);
      if (t.i >= 0) seeds.push_back(t.i);
    }
    if (moved.empty()) {
      seeds.resize(n);
      std::iota(seeds.begin(), seeds.end(), 0);
    }
    H.setZero();
    b.setZero();
    for (const auto& t : terms) add_dense(t);
    const std::vector<int> part = f.begin_part(seeds);
    std::vector<char> in(n, 0);
    for (int k : part) in[k] = 1;
    for (int s : seeds) EXPECT_TRUE(in[s]) << what << ": a term's block outside the part";
    for (const auto& t : terms)
      if (in[t.j] || (t.i >= 0 && in[t.i])) f.add_term(t.i, t.j, t.Ji, t.Jj, t.W, t.e);
    const double before = f.nonzeros();
    EXPECT_TRUE(f.factorize_part().ok()) << what;
    EXPECT_EQ(f.nonzeros(), before) << what << ": the same structure";
    const Eigen::VectorXd xs = H.llt().solve(b);
    EXPECT_LT((f.dense_product() - H).norm(), 1e-10 * H.norm()) << what;
    EXPECT_LT((f.right_hand_side() - b).norm(), 1e-10 * (1 + b.norm())) << what;
    EXPECT_LT((f.solution() - xs).norm(), 1e-9 * (1 + xs.norm())) << what;
    for (int k = 0; k < n; ++k)
      EXPECT_LT((f.solution_block(k) - xs.segment(K * k, K)).norm(), 1e-9 * (1 + xs.norm()))
          << what << " block " << k;
    return static_cast<int>(part.size());
  };
  const int newest = relinearised(*grown, {n - 1}, "grown, the newest block");
  EXPECT_LT(newest, n) << "the newest block's terms reach part of the chain only";
  relinearised(*grown, {order[0], order[n / 2]}, "grown, two blocks");
  relinearised(*fresh, {}, "from scratch, brought up to date");
  relinearised(*fresh, {order[0], order[n / 2]}, "from scratch, two blocks");
  relinearised(*fresh, {order[n - 2]}, "from scratch, one block");
  relinearised(*by_updates, {}, "by updates, brought up to date");
  relinearised(*by_updates, {order[1]}, "by updates, one block");
  relinearised(*by_updates, {order[3], order[n - 1]}, "by updates, two blocks");
}

TEST(IncrementalCholesky, GrowsAsTheDenseMatrix2) { grows_as_the_dense_matrix<2>(2); }
TEST(IncrementalCholesky, GrowsAsTheDenseMatrix3) { grows_as_the_dense_matrix<3>(3); }
TEST(IncrementalCholesky, GrowsAsTheDenseMatrix3WithRank2Loops) { grows_as_the_dense_matrix<3>(2); }
TEST(IncrementalCholesky, GrowsAsTheDenseMatrix6) { grows_as_the_dense_matrix<6>(6); }
TEST(IncrementalCholesky, GrowsAsTheDenseMatrix6WithRank1Loops) { grows_as_the_dense_matrix<6>(1); }
TEST(IncrementalCholesky, GrowsAsTheDenseMatrix6WithRank4And5Loops) {
  grows_as_the_dense_matrix<6>(4);
  grows_as_the_dense_matrix<6>(5);
}

// A new block that receives less than full rank stays singular: the update says so and names it.
TEST(IncrementalCholesky, ARankDeficientNewBlockIsRefused) {
  auto f = IncrementalCholesky::make(3);
  f->begin(0, {}, {});
  ASSERT_TRUE(f->factorize().ok());
  f->append_block();
  ASSERT_TRUE(f->update(-1, Eigen::MatrixXd(), 0, Eigen::MatrixXd::Identity(3, 3),
                        Eigen::VectorXd::Zero(3))
                  .ok());
  f->append_block();
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(3, 2);
  C(0, 0) = C(1, 1) = 1.0;  // the third direction of block 1 gets nothing
  auto s = f->update(0, C, 1, -C, Eigen::VectorXd::Zero(2));
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(f->failed_block(), 1);
  EXPECT_NE(s.message().find("not positive definite at block 1"), std::string::npos) << s.message();
}

// A part whose terms leave a pivot without information fails there, named.
TEST(IncrementalCholesky, APartWithoutInformationNamesItsFirstBlock) {
  auto f = IncrementalCholesky::make(2);
  f->begin(3, {{2, 0}, {0, 1}}, {2, 0, 1});
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(2, 2);
  f->add_term(-1, 2, I, I, I, Eigen::VectorXd::Zero(2));
  f->add_term(2, 0, -I, I, I, Eigen::VectorXd::Zero(2));
  f->add_term(0, 1, -I, I, I, Eigen::VectorXd::Zero(2));
  ASSERT_TRUE(f->factorize().ok());
  const std::vector<int> part = f->begin_part({0});
  EXPECT_EQ(part, (std::vector<int>{0, 1})) << "block 0 and the one above it, 1";
  f->add_term(2, 0, -I, I, I, Eigen::VectorXd::Zero(2));  // block 1's terms left out
  auto s = f->factorize_part();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(f->failed_block(), 1);
}

// The normal equations' factorisation names the block where it fails.
TEST(IncrementalCholesky, FactorizeNamesTheSingularBlock) {
  auto f = IncrementalCholesky::make(2);
  f->begin(3, {{0, 1}, {1, 2}}, {2, 0, 1});
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(2, 2);
  f->add_term(-1, 0, I, I, I, Eigen::VectorXd::Zero(2));
  f->add_term(0, 1, -I, I, I, Eigen::VectorXd::Zero(2));  // block 2 gets nothing
  auto s = f->factorize();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(f->failed_block(), 2);
}

}  // namespace
}  // namespace atnet::graph
