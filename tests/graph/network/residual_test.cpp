#include "atnet/graph/network/residual.hpp"

#include <gtest/gtest.h>

#include "support/derivative_checker.hpp"
#include "support/poses.hpp"

namespace atnet::graph {
namespace {

template <class Pose, class Gen>
void check(Gen gen) {
  Rng rng(9);
  for (int t = 0; t < 30; ++t) {
    const Pose xi = gen(rng), xj = gen(rng);
    Pose z = between(xi, xj);
    if (t % 2) z = gen(rng);  // also far from the optimum
    typename Pose::Jacobian Ji, Jj;
    const auto e = measurement_error(z, xi, xj, &Ji, &Jj);
    using V = typename Pose::Tangent;
    EXPECT_TRUE(test::jacobian_matches(
        [&](const Pose& x) { return V(measurement_error(z, x, xj)); }, xi, Ji, 1e-6));
    EXPECT_TRUE(test::jacobian_matches(
        [&](const Pose& x) { return V(measurement_error(z, xi, x)); }, xj, Jj, 1e-6));
    if (t % 2 == 0) EXPECT_LT(e.norm(), 1e-12);  // at the measurement the error vanishes
  }
}

TEST(Residual, JacobiansMatchCentralDifferences2D) {
  check<Pose2>([](Rng& r) { return test::random_pose2(r); });
}

TEST(Residual, JacobiansMatchCentralDifferences3D) {
  check<Pose3>([](Rng& r) { return test::random_pose3(r); });
}

TEST(Residual, G2oDefinition) {
  // 2-D: e = (Z⁻¹ (Xi⁻¹ Xj)) as (x, y, θ).
  const Pose2 z(1, 0.5, 0.3), xi(2, 1, 1.0), xj(3, 3, 2.0);
  const Pose2 expected = compose(inverse(z), compose(inverse(xi), xj));
  EXPECT_LT((measurement_error(z, xi, xj) - expected.vector()).norm(), 1e-15);
  // 3-D: the quaternion's vector part with w ≥ 0, whatever the inputs' signs.
  Pose3 a = pose3_from_planar(0, 0, 0.4), b = pose3_from_planar(1, 0, 3.0);
  b.q.coeffs() = -b.q.coeffs();
  const auto e = measurement_error(Pose3(), a, b);
  EXPECT_NEAR(e(5), std::sin(0.5 * 2.6), 1e-15);
}

}  // namespace
}  // namespace atnet::graph
