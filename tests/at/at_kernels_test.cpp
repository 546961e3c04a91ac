// The plain-array kernels behind merge and the 3-D reversal, each version by itself (the one the
// processor would not pick included) against the dense products of the paper's equations.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>

#include "../../libat/src/at_kernels.hpp"
#include "atnet/monte_carlo.hpp"
#include "atnet/pose3.hpp"

namespace {

using namespace atnet;
using M6 = Eigen::Matrix<double, 6, 6>;

M6 random_covariance(Rng& rng) {
  M6 L;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) L(r, c) = 0.3 * rng.normal();
  return L * L.transpose() + 0.01 * M6::Identity();
}

Pose3 random_pose(Rng& rng) {
  Pose3::Tangent d;
  for (int k = 0; k < 6; ++k) d(k) = 2.0 * rng.normal();
  return plus(Pose3(), d);
}

TEST(AtKernels, BothReversalsEqualTheDenseJacobianProduct) {
  Rng rng(7);
  int avx2_runs = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const Pose3 p = random_pose(rng);
    const M6 C = random_covariance(rng);
    Pose3::Jacobian J;
    (void)inverse(p, &J);  // Eq. (7): the reversal's Jacobian
    const M6 expected = J * C * J.transpose();
    const Eigen::Matrix3d R = p.rotation();
    M6 plain, avx2;
    detail::reverse3_covariance_plain(R.data(), p.t.data(), C.data(), plain.data());
    EXPECT_LT((plain - expected).cwiseAbs().maxCoeff(), 1e-12 * expected.cwiseAbs().maxCoeff());
    if (detail::reverse3_covariance_avx2(R.data(), p.t.data(), C.data(), avx2.data())) {
      ++avx2_runs;
      EXPECT_LT((avx2 - expected).cwiseAbs().maxCoeff(), 1e-12 * expected.cwiseAbs().maxCoeff());
    }
  }
  if (avx2_runs == 0) std::printf("(no AVX2 on this processor: its version was not run)\n");
}

TEST(AtKernels, MergeEqualsTheGainFormOfEquations8To10) {
  Rng rng(8);
  for (int trial = 0; trial < 50; ++trial) {
    const M6 Ca = random_covariance(rng), Cb = random_covariance(rng);
    Eigen::Matrix<double, 6, 1> d;
    for (int k = 0; k < 6; ++k) d(k) = rng.normal();
    const M6 K = Ca * (Ca + Cb).inverse();  // Eq. (8)
    Eigen::Matrix<double, 6, 1> step;
    M6 Cm;
    ASSERT_TRUE(detail::merge_kernel6(Ca.data(), Cb.data(), d.data(), step.data(), Cm.data()));
    EXPECT_LT((step - K * d).norm(), 1e-10 * (K * d).norm());         // Eq. (10)
    EXPECT_LT((Cm - (Ca - K * Ca)).cwiseAbs().maxCoeff(), 1e-10);     // Eq. (9)
    EXPECT_TRUE(Cm == Cm.transpose());
  }
  // Both claiming a component exactly (a zero row and column in each): refused, nothing written.
  M6 Ca = random_covariance(rng), Cb = random_covariance(rng);
  Ca.row(2).setZero(), Ca.col(2).setZero(), Cb.row(2).setZero(), Cb.col(2).setZero();
  Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Ones(), step;
  step.setConstant(42.0);
  M6 Cm = M6::Constant(42.0);
  EXPECT_FALSE(detail::merge_kernel6(Ca.data(), Cb.data(), d.data(), step.data(), Cm.data()));
  EXPECT_TRUE((step.array() == 42.0).all());
  EXPECT_TRUE((Cm.array() == 42.0).all());
}

}  // namespace
