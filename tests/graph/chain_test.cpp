// The algebra along a path (graph/chain.hpp) against libat's operations applied by hand: the
// paper's Fig. 1 (A ⊕ B ⊕ C ⊕ D, then merged with the sensed S, which points back: S^R), a
// reversed link and parallel links merged first; the unscented method equal to first order where
// compounding is linear; and the path's structure checked before anything is computed.
#include "atnet/graph/chain.hpp"

#include <gtest/gtest.h>

#include "atnet/io/network_io.hpp"

namespace atnet::graph {
namespace {

void expect_same(const AT2& a, const AT2& b, double tol) {
  EXPECT_LT(minus(a.mean, b.mean).norm(), tol);
  EXPECT_LT((a.cov - b.cov).norm(), tol * std::max(1.0, b.cov.norm()));
}

TEST(Chain, FigureOneByHand) {
  auto loaded = io::read_network<Pose2>(std::string(ATNET_DATA_DIR) + "/fig1.atn");
  ASSERT_TRUE(loaded.ok()) << loaded.error().message;
  const Network2& n = loaded->network;
  std::vector<FrameId> path;
  for (const char* f : {"W", "R1", "R2", "R3", "R4"}) path.push_back(*n.find_frame(f));
  const AtId S = *n.find_at("S");
  auto r = compound_path(n, path, {S});
  ASSERT_TRUE(r.ok()) << r.error().message;
  auto at = [&](const char* name) { return n.at(*n.find_at(name)).at; };
  AT2 by_hand = at("A");
  ASSERT_EQ(r->steps.size(), 4u);
  expect_same(r->steps[0].at, by_hand, 1e-15);
  const char* names[] = {"B", "C", "D"};
  for (int k = 0; k < 3; ++k) {
    by_hand = compound(by_hand, at(names[k]));
    expect_same(r->steps[k + 1].at, by_hand, 1e-12);
    EXPECT_EQ(r->steps[k + 1].to, path[k + 2]);
  }
  EXPECT_EQ(r->steps[3].expression, "A \u2295 B \u2295 C \u2295 D");
  // S is R4 → W: it enters reversed.
  ASSERT_EQ(r->merges.size(), 1u);
  EXPECT_EQ(r->merges[0].sensed_name, "S^R");
  expect_same(r->merges[0].sensed, reverse(at("S")), 1e-15);
  const AT2 merged = merge(by_hand, reverse(at("S"))).value();
  expect_same(r->at, merged, 1e-12);
  EXPECT_EQ(r->expression, "(A \u2295 B \u2295 C \u2295 D) \u2297 S^R");
}

TEST(Chain, ReversedAndParallelLinks) {
  Network2 n;
  for (const char* f : {"a", "b", "c"}) EXPECT_TRUE(n.add_frame(f).ok());
  const AT2 P{Pose2(1, 0.2, 0.1), Eigen::Vector3d(0.01, 0.02, 0.003).asDiagonal()};
  const AT2 Q{Pose2(0.9, 0.25, 0.12), Eigen::Vector3d(0.02, 0.01, 0.002).asDiagonal()};
  const AT2 R{Pose2(-0.5, 0.3, -0.2), Eigen::Vector3d(0.03, 0.01, 0.001).asDiagonal()};
  EXPECT_TRUE(n.add_at("P", 0, 1, P).ok());
  EXPECT_TRUE(n.add_at("Q", 1, 0, reverse(Q)).ok());  // b → a, parallel to P once reversed
  EXPECT_TRUE(n.add_at("R", 2, 1, R).ok());           // c → b: the second link reversed
  auto r = compound_path(n, {0, 1, 2});
  ASSERT_TRUE(r.ok()) << r.error().message;
  const AT2 ab = merge(P, reverse(reverse(Q))).value();
  expect_same(r->steps[0].at, ab, 1e-12);
  expect_same(r->at, compound(ab, reverse(R)), 1e-12);
  EXPECT_EQ(r->expression, "(P \u2297 Q^R) \u2295 R^R");
  // Without angular error compounding is linear: the unscented method equals first order.
  Network2 lin;
  for (const char* f : {"a", "b", "c"}) EXPECT_TRUE(lin.add_frame(f).ok());
  AT2 P0 = P, R0 = R;
  P0.cov(2, 2) = 0, R0.cov(2, 2) = 0;
  EXPECT_TRUE(lin.add_at("P", 0, 1, P0).ok());
  EXPECT_TRUE(lin.add_at("R", 2, 1, R0).ok());
  auto fo = compound_path(lin, {0, 1, 2});
  auto ut = compound_path(lin, {0, 1, 2}, {}, ChainMethod::kUnscented);
  ASSERT_TRUE(fo.ok() && ut.ok());
  expect_same(ut->at, fo->at, 1e-12);
}

TEST(Chain, TheStructureIsCheckedFirst) {
  Network2 n;
  for (const char* f : {"a", "b", "c"}) EXPECT_TRUE(n.add_frame(f).ok());
  EXPECT_TRUE(n.add_at("P", 0, 1, AT2{Pose2(1, 0, 0), Eigen::Matrix3d::Identity() * 0.01}).ok());
  EXPECT_TRUE(n.add_at("X", 1, 2, AT2{Pose2(1, 0, 0), Eigen::Matrix3d::Identity() * 0.01}).ok());
  EXPECT_EQ(check_path(n, {0, 2}).message(), "no AT between 'a' and 'c'");
  EXPECT_FALSE(check_path(n, {0}).ok());
  EXPECT_EQ(check_path(n, {0, 1}, {1}).message(), "AT 'X' is not between 'a' and 'b'");
  EXPECT_TRUE(check_path(n, {0, 1, 2}, {}).ok());
  EXPECT_FALSE(compound_path(n, {0, 2}).ok());
}

}  // namespace
}  // namespace atnet::graph
