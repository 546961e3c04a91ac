// The unscented transform against closed forms (a linear function: exactly first order) and
// against Monte Carlo (a chain with large angular error: closer than first order).
#include "atnet/unscented.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "atnet/monte_carlo.hpp"

namespace atnet {
namespace {

TEST(Unscented, EqualsFirstOrderWhereCompoundingIsLinear) {
  // No angular error: compounding is linear in the translations.
  std::vector<AT2> chain;
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    C(0, 0) = 0.01 * (k + 1);
    C(1, 1) = 0.02;
    C(0, 1) = C(1, 0) = 0.005;
    chain.push_back({Pose2(1.0, 0.2 * k, 0.3 * k), C});
  }
  const auto fo = compound_chain<Pose2>(chain);
  const auto ut = unscented_compound_chain<Pose2>(chain);
  EXPECT_LT((ut.mean.vector() - fo.mean.vector()).norm(), 1e-12);
  EXPECT_LT((ut.cov - fo.cov).norm(), 1e-12);
}

template <class Pose>
void closer_to_monte_carlo(const std::vector<ApproxTransform<Pose>>& chain) {
  const auto fo = compound_chain<Pose>(chain);
  const auto ut = unscented_compound_chain<Pose>(chain);
  const auto mc = monte_carlo_compound_chain<Pose>(chain, 200000, 9);
  const auto& c = mc.sampled.at.cov;
  const double fo_error = (fo.cov - c).norm() / c.norm();
  const double ut_error = (ut.cov - c).norm() / c.norm();
  EXPECT_LT(ut_error, 0.7 * fo_error) << "first order " << fo_error << ", unscented " << ut_error;
  const double fo_mean = minus(fo.mean, mc.sampled.at.mean).norm();
  const double ut_mean = minus(ut.mean, mc.sampled.at.mean).norm();
  EXPECT_LT(ut_mean, 0.1 * fo_mean) << fo_mean << " " << ut_mean;
}

TEST(Unscented, CloserToMonteCarloThanFirstOrderOnAFiveDegreeChain) {
  const double s = 5.0 * M_PI / 180;
  closer_to_monte_carlo(std::vector<AT2>(
      15, AT2{Pose2(1, 0, 0.1), Eigen::Vector3d(0.0025, 0.0025, s * s).asDiagonal()}));
  Pose3::Covariance C = Pose3::Covariance::Zero();
  C.diagonal() << 0.0025, 0.0025, 0.0025, s * s, s * s, s * s;
  closer_to_monte_carlo(std::vector<AT3>(10, AT3{pose3_from_planar(1, 0, 0.1), C}));
}

}  // namespace
}  // namespace atnet
