#include "atnet/graph/uncertainty/marginals.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "atnet/graph/network/noise.hpp"
#include "atnet/graph/network/residual.hpp"
#include "support/networks.hpp"

namespace atnet::graph {
namespace {

// The information matrix at the poses, assembled densely and independently of the library's
// block-sparse assembly: H = Σ Jᵀ Ω J over the free frames (reference frame 0 removed).
template <class Pose>
Eigen::MatrixXd dense_information(const Network<Pose>& n, const std::vector<Pose>& x) {
  constexpr int B = Pose::kDof;
  const int m = n.frame_count() - 1;
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(B * m, B * m);
  for (const auto& e : n.ats()) {
    typename Pose::Jacobian Ji, Jj;
    measurement_error(e.at.mean, x[e.from], x[e.to], &Ji, &Jj);
    const auto W = information_from_covariance(e.at.mean, e.at.cov, NoiseModel::kG2oLocal).value();
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(B, B * m);
    if (e.from > 0) J.block(0, B * (e.from - 1), B, B) = Ji;
    if (e.to > 0) J.block(0, B * (e.to - 1), B, B) = Jj;
    H += J.transpose() * W * J;
  }
  return H;
}

template <class Pose>
void against_dense_inverse(int frames) {
  constexpr int B = Pose::kDof;
  test::SyntheticOptions so;
  so.frames = frames;
  so.loop_closures = frames / 3;
  const auto s = test::synthetic_network<Pose>(so);
  auto e = estimate(s.network);
  ASSERT_TRUE(e.ok());
  auto m = Marginals<Pose>::compute(s.network, e.value());
  ASSERT_TRUE(m.ok()) << m.error().message;
  const Eigen::MatrixXd H = dense_information(s.network, e->poses);
  const Eigen::MatrixXd P = H.llt().solve(Eigen::MatrixXd::Identity(H.rows(), H.cols()));
  auto block = [&](int a, int b) { return P.block(B * (a - 1), B * (b - 1), B, B); };
  // Off-pattern pairs first (before the inverse subset exists), then everything from it.
  Rng rng(5);
  std::vector<std::pair<int, int>> pairs;
  for (int k = 0; k < 40; ++k)
    pairs.push_back({1 + static_cast<int>(rng.uniform() * (frames - 1)),
                     1 + static_cast<int>(rng.uniform() * (frames - 1))});
  for (auto [a, b] : pairs) {
    const Eigen::MatrixXd C = m->cross_covariance(a, b);
    EXPECT_LT((C - block(a, b)).norm(), 1e-9 * block(a, a).norm()) << a << "," << b;
  }
  const auto& all = m->all_covariances();
  EXPECT_TRUE(m->has_inverse_subset());
  for (int f = 1; f < frames; ++f) {
    EXPECT_LT((all[f] - block(f, f)).norm(), 1e-9 * block(f, f).norm()) << f;
  }
  EXPECT_EQ(all[0].norm(), 0.0);  // the reference frame
  // Every pair an AT couples is on the factor's pattern: read from the inverse subset.
  for (const auto& at : s.network.ats()) {
    if (at.from == 0 || at.to == 0) continue;
    const Eigen::MatrixXd C = m->cross_covariance(at.from, at.to);
    EXPECT_LT((C - block(at.from, at.to)).norm(), 1e-9 * block(at.from, at.from).norm())
        << at.from << "," << at.to;
  }
  for (auto [a, b] : pairs) {
    const Eigen::MatrixXd C = m->cross_covariance(a, b);
    EXPECT_LT((C - block(a, b)).norm(), 1e-9 * block(a, a).norm()) << a << "," << b;
  }
  // relative(a, b) from the dense joint marginal.
  for (auto [a, b] : pairs) {
    typename Pose::Jacobian Ja, Jb;
    between(e->poses[a], e->poses[b], &Ja, &Jb);
    Eigen::MatrixXd J(B, 2 * B);
    J << Ja, Jb;
    Eigen::MatrixXd joint(2 * B, 2 * B);
    joint << block(a, a), block(a, b), block(b, a), block(b, b);
    const Eigen::MatrixXd expected = J * joint * J.transpose();
    const auto r = m->relative(a, b);
    ASSERT_TRUE(r.ok());
    EXPECT_LT((r->cov - expected).norm(), 1e-9 * std::max(expected.norm(), 1e-12)) << a << "," << b;
  }
}

TEST(Marginals, MatchDenseInverse2D) { against_dense_inverse<Pose2>(200); }
TEST(Marginals, MatchDenseInverse3D) { against_dense_inverse<Pose3>(120); }

template <class Pose>
void gauge_invariance() {
  const auto s = test::synthetic_network<Pose>({});
  // Both solves run to the optimum's rounding level, so what differs is the gauge alone.
  EstimateOptions o0, o1;
  o0.relative_chi2_tolerance = o1.relative_chi2_tolerance = 1e-16;
  o0.step_tolerance = o1.step_tolerance = 1e-13;
  o1.reference = {57};
  auto e0 = estimate(s.network, o0);
  auto e1 = estimate(s.network, o1);
  ASSERT_TRUE(e0.ok() && e1.ok());
  auto m0 = Marginals<Pose>::compute(s.network, e0.value());
  auto m1 = Marginals<Pose>::compute(s.network, e1.value());
  for (auto [a, b] :
       std::vector<std::pair<int, int>>{{3, 80}, {0, 57}, {57, 0}, {20, 21}, {99, 1}}) {
    const auto r0 = m0->relative(a, b).value(), r1 = m1->relative(a, b).value();
    EXPECT_LT(minus(r0.mean, r1.mean).norm(), 1e-8);
    EXPECT_LT((r0.cov - r1.cov).norm(), 1e-8 * r0.cov.norm()) << a << "," << b;
  }
}

TEST(Marginals, GaugeInvariance2D) { gauge_invariance<Pose2>(); }
TEST(Marginals, GaugeInvariance3D) { gauge_invariance<Pose3>(); }

TEST(Marginals, RelativeAgreesWithMonteCarloOfTheLinearisedPosterior) {
  test::SyntheticOptions so;
  so.frames = 30;
  so.loop_closures = 10;
  const auto s = test::synthetic_network<Pose2>(so);
  auto e = estimate(s.network);
  auto m = Marginals<Pose2>::compute(s.network, e.value());
  const Eigen::MatrixXd H = dense_information(s.network, e->poses);
  const Eigen::MatrixXd P = H.llt().solve(Eigen::MatrixXd::Identity(H.rows(), H.cols()));
  const Eigen::MatrixXd L = P.llt().matrixL();
  Rng rng(8);
  const int a = 4, b = 25, N = 100000;
  std::vector<Pose2> samples;
  for (int k = 0; k < N; ++k) {
    Eigen::VectorXd z(P.rows());
    for (int i = 0; i < z.size(); ++i) z(i) = rng.normal();
    const Eigen::VectorXd d = L * z;
    const Pose2 xa = plus(e->poses[a], Eigen::Vector3d(d.segment<3>(3 * (a - 1))));
    const Pose2 xb = plus(e->poses[b], Eigen::Vector3d(d.segment<3>(3 * (b - 1))));
    samples.push_back(between(xa, xb));
  }
  const auto r = m->relative(a, b).value();
  const auto check = compare_with_samples<Pose2>(r, samples);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      EXPECT_LT(std::abs(check.cov_error(i, j)), 0.01 + 4 * check.cov_error_sigma(i, j))
          << i << "," << j;
}

TEST(Marginals, FramesInDifferentComponentsAreAnError) {
  auto s = test::synthetic_network<Pose2>({});
  const FrameId x = s.network.add_frame("x").value(), y = s.network.add_frame("y").value();
  s.network.add_at("Z", x, y, AT2{Pose2(1, 0, 0), Eigen::Matrix3d::Identity()}).value();
  s.network.frames()[x].fixed = true;
  s.network.frames()[0].fixed = true;
  auto e = estimate(s.network);
  ASSERT_TRUE(e.ok()) << e.error().message;
  auto m = Marginals<Pose2>::compute(s.network, e.value());
  ASSERT_TRUE(m.ok());
  const auto r = m->relative(3, y);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("different components"), std::string::npos);
  EXPECT_TRUE(m->relative(x, y).ok());
}

TEST(Marginals, FrameIdsAreRangeChecked) {
  test::SyntheticOptions so;
  so.frames = 10;
  so.loop_closures = 2;
  const auto s = test::synthetic_network<Pose2>(so);
  auto e = estimate(s.network);
  ASSERT_TRUE(e.ok());
  auto m = Marginals<Pose2>::compute(s.network, e.value());
  ASSERT_TRUE(m.ok());
  EXPECT_THROW(m->covariance(10), std::out_of_range);
  EXPECT_THROW(m->cross_covariance(-1, 3), std::out_of_range);
  EXPECT_NO_THROW(m->covariance(9));
  auto r = m->relative(0, 10);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("out of range"), std::string::npos);
}

}  // namespace
}  // namespace atnet::graph
