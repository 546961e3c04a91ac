// The sensing procedure of Section 6.2 on the recursive estimator's map: feasibility, the χ²
// gate, merging several sensings, planning, and polar and spherical sensings through the
// nonlinear model — each against an independent computation written in the test.
#include "atnet/graph/recursive/recursive.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <filesystem>
#include <numeric>

#include "atnet/gaussian.hpp"
#include "atnet/graph/network/simulate.hpp"
#include "atnet/monte_carlo.hpp"
#include "atnet/polar.hpp"
#include "factor/incremental_cholesky.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/graph/network/residual.hpp"
#include "atnet/graph/uncertainty/trust.hpp"
#include "atnet/io/network_io.hpp"
#include "support/shared_data.hpp"
#include "support/networks.hpp"
#include "support/recursive_logs.hpp"

namespace atnet::graph {
namespace {

using test::pose_gap;
using test::synthetic;

TEST(Sensing, FeasibilityOfTheMapsPrediction) {
  const auto s = synthetic<Pose2>(30, 8, /*angular_error=*/true, 11);
  auto map = std::move(replay(s.network)).value();
  const FieldOfView fov{6.0, 1.2, 0.2};
  auto f = map.feasibility(20, 23, fov, 0.9);
  ASSERT_TRUE(f.ok()) << f.error().message;
  const AT2 rel = map.relative(20, 23).value();
  EXPECT_LT(pose_gap(f->predicted.mean, rel.mean), 1e-15);
  const auto want =
      feasibility(Eigen::Vector2d(rel.mean.x, rel.mean.y), rel.cov.topLeftCorner<2, 2>(), fov, 0.9)
          .value();
  EXPECT_EQ(f->feasibility.probability, want.probability);
  EXPECT_EQ(f->feasibility.inside, want.inside);
  EXPECT_FALSE(map.feasibility(20, 99, fov, 0.9).ok());
}

// ---- the sensing procedure -----------------------------------------------------------------

// A linear map (no angular error) after a synthetic log.
RecursiveEstimator<Pose2> linear_map() {
  const auto s = synthetic<Pose2>(30, 8, /*angular_error=*/false, 11);
  return std::move(replay(s.network)).value();
}

AT2 exact_rotation(const AT2& a) {
  AT2 out = a;
  out.cov.row(2).setZero();
  out.cov.col(2).setZero();
  return out;
}

TEST(Sensing, GateAcceptsAndRejectsAtTheChi2Quantile) {
  for (double P : {0.9, 0.99}) {
    int rejected = 0;
    for (double f : {0.999, 1.001}) {
      auto map = linear_map();
      const FrameId i = 4, j = 21;
      const AT2 pred = map.relative(i, j).value();
      const Eigen::Matrix2d R = Eigen::Vector2d(0.02, 0.03).asDiagonal();
      const Eigen::Matrix2d S = pred.cov.topLeftCorner<2, 2>() + R;
      const double k2 = chi2_quantile(P, 2);
      // An innovation along a direction, scaled to a Mahalanobis distance just inside / outside.
      const Eigen::Vector2d dir = Eigen::Vector2d(0.6, -0.8);
      const double unit = dir.dot(S.inverse() * dir);
      const Eigen::Vector2d nu = dir * std::sqrt(f * k2 / unit);
      AT2 z;
      z.mean = Pose2(pred.mean.x + nu.x(), pred.mean.y + nu.y(), pred.mean.theta());
      z.cov = Eigen::Matrix3d::Zero();
      z.cov.topLeftCorner<2, 2>() = R;
      const auto poses = map.poses();
      const int ats = map.network().at_count();
      auto rep = map.sense(i, j, std::span<const AT2>(&z, 1), P);
      ASSERT_TRUE(rep.ok()) << rep.error().message;
      EXPECT_NEAR(rep->gate.threshold, k2, 1e-12);
      EXPECT_NEAR(rep->gate.distance_squared, f * k2, 1e-9 * k2);
      EXPECT_EQ(rep->applied, f < 1.0) << P << " " << f;
      if (!rep->applied) {  // a glitch: reported, the map untouched
        EXPECT_EQ(rep->step.kind, StepKind::kRejected);
        EXPECT_EQ(map.network().at_count(), ats);
        for (FrameId g = 0; g < map.network().frame_count(); ++g)
          EXPECT_EQ(map.pose(g).vector(), poses[g].vector());
      } else {
        EXPECT_EQ(map.network().at_count(), ats + 1);
      }
      rejected += map.statistics().rejected;
    }
    EXPECT_EQ(rejected, 1);
  }
}

TEST(Sensing, RotationContradictingAnExactMapIsRejected) {
  auto map = linear_map();
  AT2 z = exact_rotation(map.relative(2, 9).value());
  z.mean = Pose2(z.mean.x, z.mean.y, z.mean.theta() + 0.01);
  z.cov.topLeftCorner<2, 2>() += Eigen::Matrix2d::Identity();
  auto rep = map.sense(2, 9, std::span<const AT2>(&z, 1), 0.99);
  ASSERT_TRUE(rep.ok());
  EXPECT_FALSE(rep->applied);
  EXPECT_TRUE(std::isinf(rep->gate.distance_squared));
}

// The planned covariance is the covariance actually obtained after making the sensing.
TEST(Sensing, PlannedCovarianceEqualsTheActualOne) {
  auto map = linear_map();
  const FrameId i = 3, j = 25, a = 0, b = 28;
  AT2 z = exact_rotation(map.relative(i, j).value());
  z.cov.topLeftCorner<2, 2>() << 0.004, 0.001, 0.001, 0.002;
  auto plan = map.plan(i, j, z.cov, a, b);
  ASSERT_TRUE(plan.ok()) << plan.error().message;
  const AT2 before = map.relative(a, b).value();
  EXPECT_LT((plan->before.cov - before.cov).norm(), 1e-15 * before.cov.norm());
  EXPECT_LT(plan->after.cov.trace(), before.cov.trace());  // it helps
  auto rep = map.sense(i, j, std::span<const AT2>(&z, 1), 0.999);
  ASSERT_TRUE(rep.ok());
  ASSERT_TRUE(rep->applied);
  const AT2 actual = map.relative(a, b).value();
  EXPECT_LT((plan->after.cov - actual.cov).norm(), 1e-9 * actual.cov.norm());
  // Independent check: the batch estimator on the map with the sensing.
  auto batch = estimate(map.network());
  auto m = Marginals<Pose2>::compute(map.network(), batch.value());
  EXPECT_LT((m->relative(a, b).value().cov - plan->after.cov).norm(), 1e-9 * actual.cov.norm());

  // The doorway question: the probability that frame b lies in a region, before and after.
  const Eigen::Vector2d c(actual.mean.x, actual.mean.y);
  const Polygon door = {c + Eigen::Vector2d(-0.08, -0.3), c + Eigen::Vector2d(0.08, -0.3),
                        c + Eigen::Vector2d(0.08, 0.3), c + Eigen::Vector2d(-0.08, 0.3)};
  const double p0 = probability_in_polygon(c, plan->before.cov.topLeftCorner<2, 2>(), door).value();
  const double p1 = probability_in_polygon(c, plan->after.cov.topLeftCorner<2, 2>(), door).value();
  EXPECT_GT(p1, p0);
  EXPECT_TRUE(std::isnan(plan->probability_before));  // no region asked for
  // The same from plan() with the region, on a fresh map (the sensing not yet made).
  auto fresh = linear_map();
  auto with_region = fresh.plan(i, j, z.cov, a, b, door);
  ASSERT_TRUE(with_region.ok()) << with_region.error().message;
  const Eigen::Vector2d c0(plan->before.mean.x, plan->before.mean.y);  // the mean before
  EXPECT_NEAR(with_region->probability_before,
              probability_in_polygon(c0, plan->before.cov.topLeftCorner<2, 2>(), door).value(),
              1e-12);
  EXPECT_NEAR(with_region->probability_after,
              probability_in_polygon(c0, plan->after.cov.topLeftCorner<2, 2>(), door).value(),
              1e-9);
  EXPECT_GT(with_region->probability_after, with_region->probability_before);
  const Polygon bowtie = {{0, 0}, {1, 1}, {1, 0}, {0, 1}};
  EXPECT_FALSE(fresh.plan(i, j, z.cov, a, b, bowtie).ok());
}

TEST(Sensing, PlanWithAngularErrorMatchesToFirstOrder) {
  const auto s = synthetic<Pose2>(40, 10, /*angular_error=*/true, 5);
  auto map = std::move(replay(s.network)).value();
  ASSERT_TRUE(map.relinearise().ok());
  const FrameId i = 5, j = 33, a = 0, b = 39;
  AT2 z = map.relative(i, j).value();  // a sensing that agrees with the map: no mean shift
  z.cov = Eigen::Vector3d(1e-3, 2e-3, 1e-4).asDiagonal();
  auto plan = map.plan(i, j, z.cov, a, b);
  ASSERT_TRUE(plan.ok());
  auto rep = map.sense(i, j, std::span<const AT2>(&z, 1), 0.99);
  ASSERT_TRUE(rep.ok() && rep->applied);
  const AT2 actual = map.relative(a, b).value();
  EXPECT_LT((plan->after.cov - actual.cov).norm(), 1e-6 * actual.cov.norm());
}

TEST(Sensing, SeveralSensingsAreMergedBeforeTheUpdate) {
  auto one = linear_map(), many = linear_map();
  const FrameId i = 6, j = 17;
  const AT2 pred = exact_rotation(one.relative(i, j).value());
  std::vector<AT2> zs;
  Rng rng(3);
  for (int k = 0; k < 3; ++k) {
    AT2 z = pred;
    z.cov.topLeftCorner<2, 2>() << 0.01 * (k + 1), 0.002, 0.002, 0.02;
    z.mean = Pose2(pred.mean.x + 0.05 * rng.normal(), pred.mean.y + 0.05 * rng.normal(),
                   pred.mean.theta());
    zs.push_back(z);
  }
  auto merged = merge_all(std::span<const AT2>(zs)).value();
  auto a = many.sense(i, j, std::span<const AT2>(zs), 0.999);
  auto b = one.sense(i, j, std::span<const AT2>(&merged, 1), 0.999);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->merged, 3);
  ASSERT_TRUE(a->applied && b->applied);
  EXPECT_EQ(many.network().at_count(), one.network().at_count());
  for (FrameId f = 0; f < one.network().frame_count(); ++f)
    EXPECT_LT(pose_gap(many.pose(f), one.pose(f)), 1e-12);
}

// Several range-bearing sensings of one relation that pass their gates are merged (Eqs. 8–10 on
// the polar vectors): against the information form written here, C = (Σ Cₖ⁻¹)⁻¹ and
// z = C Σ Cₖ⁻¹ zₖ, the bearings taken about the first (they straddle ±π, so a merge that does not
// wrap them lands on the wrong side of the circle). Full, different covariances: a gain built
// from the wrong sensing's covariance moves both z and C.
TEST(Sensing, SeveralPolarSensingsMergeInTheInformationForm) {
  // A landmark straight behind r1 (bearing π, where the bearings' cut is), known to 10 cm, and
  // three sensings of it near the prediction, each passing its own gate.
  Network2 net;
  for (const char* f : {"w", "r1", "lm"}) ASSERT_TRUE(net.add_frame(f).ok());
  ASSERT_TRUE(net.add_at("A", 0, 1, AT2{Pose2(1.0, 0.0, 0.1), Eigen::Vector3d(0.01, 0.01, 0.001).asDiagonal()}).ok());
  ASSERT_TRUE(net.add_at("B", 1, 2, AT2{Pose2(-3.0, 0.0, 0.0), Eigen::Vector3d(0.01, 0.01, 0.001).asDiagonal()}).ok());
  auto map = std::move(replay(net)).value();
  const FrameId i = *map.network().find_frame("r1"), j = *map.network().find_frame("lm");
  const AT2 pred = map.relative(i, j).value();
  const double r = std::hypot(pred.mean.x, pred.mean.y), phi = std::atan2(pred.mean.y, pred.mean.x);
  std::vector<PolarSensing> z(3);
  const double bearings[3] = {M_PI - 0.004, M_PI + 0.006, M_PI - 0.001};
  const double ranges[3] = {r + 0.02, r - 0.01, r + 0.005};
  const double sr[3] = {0.02, 0.03, 0.015}, sb[3] = {0.004, 0.002, 0.005}, rho[3] = {0.3, -0.5, 0.1};
  for (int k = 0; k < 3; ++k) {
    z[k].z = Eigen::Vector2d(ranges[k], wrap_angle(bearings[k]));
    Eigen::Matrix2d C;
    C << sr[k] * sr[k], rho[k] * sr[k] * sb[k], rho[k] * sr[k] * sb[k], sb[k] * sb[k];
    z[k].cov = C;
  }
  ASSERT_NEAR(std::abs(phi), M_PI, 1e-6);
  ASSERT_GT(z[0].z(1), 3.0);   // just below +π
  ASSERT_LT(z[1].z(1), -3.0);  // and just above −π: they straddle the cut
  Eigen::Matrix2d info = Eigen::Matrix2d::Zero();
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector2d v = z[k].z;
    v(1) = z[0].z(1) + wrap_angle(v(1) - z[0].z(1));  // about the first bearing
    const Eigen::Matrix2d W = z[k].cov.inverse();
    info += W;
    sum += W * v;
  }
  const Eigen::Matrix2d C = info.inverse();
  Eigen::Vector2d expected = C * sum;
  expected(1) = wrap_angle(expected(1));
  auto rep = map.sense_polar(i, j, z, 1.0 - 1e-12);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  EXPECT_EQ(rep->merged, 3);
  for (const auto& g : rep->each) EXPECT_TRUE(g.accepted);
  ASSERT_EQ(rep->observation.size(), 2);
  EXPECT_NEAR(rep->observation(0), expected(0), 1e-12);
  EXPECT_NEAR(wrap_angle(rep->observation(1) - expected(1)), 0.0, 1e-12);
  EXPECT_LT((rep->observation_cov - C).norm(), 1e-12 * C.norm());
}

// A range-bearing sensing through the nonlinear model, checked against an independent dense
// Gauss-Newton with numerical Jacobians written here.
TEST(Sensing, PolarSensingThroughTheNonlinearModel) {
  const auto s = synthetic<Pose2>(8, 0, /*angular_error=*/true, 9);
  auto map = std::move(replay(s.network)).value();
  const FrameId i = 1, j = 6;
  const AT2 pred = map.relative(i, j).value();
  PolarSensing z;
  const double r = std::hypot(pred.mean.x, pred.mean.y), phi = std::atan2(pred.mean.y, pred.mean.x);
  z.z = Eigen::Vector2d(r + 0.05, phi - 0.01);
  z.cov = Eigen::Vector2d(0.01 * 0.01, 0.005 * 0.005).asDiagonal();
  auto rep = map.sense_polar(i, j, std::span<const PolarSensing>(&z, 1), 0.999);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  ASSERT_TRUE(rep->applied);
  ASSERT_TRUE(map.relinearise().ok());

  // Dense GN over frames 1..7 (0 fixed) with finite-difference Jacobians.
  const auto& net = map.network();
  const int n = net.frame_count() - 1;
  auto residuals = [&](const Eigen::VectorXd& x) {
    auto pose = [&](FrameId f) {
      return f == 0 ? map.pose(0) : Pose2(Eigen::Vector3d(x.segment<3>(3 * (f - 1))));
    };
    Eigen::VectorXd res(3 * net.at_count() + 2);
    for (AtId k = 0; k < net.at_count(); ++k) {
      const auto& e = net.at(k);
      const auto W =
          information_from_covariance(e.at.mean, e.at.cov, NoiseModel::kG2oLocal).value();
      const Eigen::Matrix3d U = W.llt().matrixU();
      res.segment<3>(3 * k) = U * measurement_error(e.at.mean, pose(e.from), pose(e.to));
    }
    const Pose2 d = between(pose(i), pose(j));
    Eigen::Vector2d e(std::hypot(d.x, d.y) - z.z(0), wrap_angle(std::atan2(d.y, d.x) - z.z(1)));
    res.tail<2>() = Eigen::Vector2d(e(0) / 0.01, e(1) / 0.005);
    return res;
  };
  Eigen::VectorXd x(3 * n);
  for (FrameId f = 1; f <= n; ++f) x.segment<3>(3 * (f - 1)) = map.pose(f).vector();
  x.array() += 0.01;  // start off the optimum
  Eigen::MatrixXd J(3 * net.at_count() + 2, 3 * n);
  for (int it = 0; it < 20; ++it) {
    const Eigen::VectorXd r0 = residuals(x);
    for (int c = 0; c < 3 * n; ++c) {
      Eigen::VectorXd xp = x, xm = x;
      xp(c) += 1e-6;
      xm(c) -= 1e-6;
      J.col(c) = (residuals(xp) - residuals(xm)) / 2e-6;
    }
    x -= (J.transpose() * J).ldlt().solve(J.transpose() * r0);
  }
  for (FrameId f = 1; f <= n; ++f)
    EXPECT_LT((map.pose(f).vector() - x.segment<3>(3 * (f - 1))).cwiseAbs().maxCoeff(), 1e-7) << f;
  const Eigen::MatrixXd Sigma = (J.transpose() * J).inverse();
  // Frame j's global covariance (relative to the fixed frame 0) in x, y, θ coordinates equals
  // the parent-frame convention for a pose relative to the origin.
  const Eigen::Matrix3d got = map.relative(0, j).value().cov;
  const Eigen::Matrix3d want = Sigma.block<3, 3>(3 * (j - 1), 3 * (j - 1));
  EXPECT_LT((got - want).norm(), 1e-5 * want.norm());
}

TEST(Sensing, PolarViaAppendixBAgreesWithTheNonlinearModel) {
  const auto s = synthetic<Pose2>(10, 2, /*angular_error=*/true, 4);
  auto a = std::move(replay(s.network)).value();
  auto b = std::move(replay(s.network)).value();
  const FrameId i = 2, j = 8;
  const AT2 pred = a.relative(i, j).value();
  PolarReading reading;
  reading.range = std::hypot(pred.mean.x, pred.mean.y) + 0.002;
  reading.bearing = std::atan2(pred.mean.y, pred.mean.x) + 0.001;
  reading.heading = pred.mean.theta();
  reading.cov = Eigen::Vector3d(1e-6, 1e-6, 1e2).asDiagonal();  // heading: no information
  const AT2 cart = polar_to_cartesian(reading);
  PolarSensing z;
  z.z = Eigen::Vector2d(reading.range, reading.bearing);
  z.cov = reading.cov.topLeftCorner<2, 2>();
  ASSERT_TRUE(a.sense(i, j, std::span<const AT2>(&cart, 1), 0.999)->applied);
  ASSERT_TRUE(b.sense_polar(i, j, std::span<const PolarSensing>(&z, 1), 0.999)->applied);
  ASSERT_TRUE(a.relinearise().ok() && b.relinearise().ok());
  for (FrameId f = 0; f < a.network().frame_count(); ++f)
    EXPECT_LT(pose_gap(a.pose(f), b.pose(f)), 1e-4) << f;
}

// In 3-D: a range-azimuth-elevation sensing through the nonlinear model agrees with the same
// sensing mapped to Cartesian coordinates (Appendix B) and given as an AT whose rotation carries
// no information.
TEST(Sensing, SphericalSensingAgreesWithItsCartesianMapping) {
  const auto s = synthetic<Pose3>(10, 2, /*angular_error=*/true, 6);
  auto a = std::move(replay(s.network)).value();
  auto b = std::move(replay(s.network)).value();
  const FrameId i = 1, j = 8;
  const AT3 pred = a.relative(i, j).value();
  const Eigen::Vector3d t = pred.mean.t;
  SphericalReading reading;
  reading.range = t.norm() + 0.002;
  reading.azimuth = std::atan2(t.y(), t.x()) - 0.001;
  reading.elevation = std::atan2(t.z(), std::hypot(t.x(), t.y())) + 0.001;
  reading.cov = Eigen::Vector3d(1e-6, 1e-6, 1e-6).asDiagonal();
  const UncertainPoint3 point = spherical_to_cartesian(reading);
  AT3 cart;
  cart.mean = Pose3(point.mean, pred.mean.q);
  cart.cov = Eigen::Matrix<double, 6, 6>::Zero();
  cart.cov.topLeftCorner<3, 3>() = point.cov;
  cart.cov.bottomRightCorner<3, 3>() = 1e2 * Eigen::Matrix3d::Identity();
  PolarSensing z;
  z.z = Eigen::Vector3d(reading.range, reading.azimuth, reading.elevation);
  z.cov = reading.cov;
  auto ra = a.sense(i, j, std::span<const AT3>(&cart, 1), 0.999);
  auto rb = b.sense_polar(i, j, std::span<const PolarSensing>(&z, 1), 0.999);
  ASSERT_TRUE(ra.ok() && rb.ok()) << (ra.ok() ? rb.error().message : ra.error().message);
  ASSERT_TRUE(ra->applied && rb->applied);
  EXPECT_EQ(rb->gate.threshold, chi2_quantile(0.999, 3));
  ASSERT_TRUE(a.relinearise().ok() && b.relinearise().ok());
  double moved = 0.0;
  for (FrameId f = 0; f < a.network().frame_count(); ++f) {
    EXPECT_LT(pose_gap(a.pose(f), b.pose(f)), 2e-4) << f;
    moved = std::max(moved, pose_gap(a.pose(f), std::move(replay(s.network)).value().pose(f)));
  }
  EXPECT_GT(moved, 1e-3);  // the sensing did move the map
  const Eigen::Matrix3d ca = a.relative(i, j)->cov.topLeftCorner<3, 3>();
  const Eigen::Matrix3d cb = b.relative(i, j)->cov.topLeftCorner<3, 3>();
  EXPECT_LT((ca - cb).norm(), 0.02 * cb.norm());
  // A bad polar sensing is an error, not an update.
  PolarSensing bad = z;
  bad.z(0) = -1.0;
  EXPECT_FALSE(b.sense_polar(i, j, std::span<const PolarSensing>(&bad, 1), 0.99).ok());
  bad = z;
  bad.cov(0, 0) = -1.0;
  EXPECT_FALSE(b.sense_polar(i, j, std::span<const PolarSensing>(&bad, 1), 0.99).ok());
}

}  // namespace
}  // namespace atnet::graph

namespace atnet::graph {
namespace {

// A log: w → r1 → r2, the landmark lm from w, then sensings of lm from r2 (SENSINGS).
Network2 sensed_log(const std::string& sensings) {
  const std::string text =
      "at A w r1 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at B r1 r2 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at L w lm 3 1 0 sigma 0.1 0.1 0.05\n" +
      sensings;
  auto r = io::parse_network(text, "glitch.atn");
  EXPECT_TRUE(r.ok()) << r.error().message;
  return std::get<io::Loaded<Pose2>>(r.value()).network;
}

// The d² of one sensing against the map of the first three ATs, written out here: the
// prediction r2 → lm by compounding (a chain: the reducer's series steps, Eqs. 1-7) and the
// innovation with both covariances summed.
double own_d2(const AT2& z) {
  const Network2 n = sensed_log("");
  const AT2 r2_lm = compound(reverse(compound(n.at(0).at, n.at(1).at)), n.at(2).at);
  const Eigen::Vector3d v = minus(z.mean, r2_lm.mean);
  return v.dot((r2_lm.cov + z.cov).ldlt().solve(v));
}

TEST(Sensing, AGlitchBesideAGoodSensingIsRejectedAloneByItsOwnName) {
  // S1 agrees with the map; G, a sensing of the same relation right after it, is metres off.
  const Network2 net = sensed_log(
      "sense S1 r2 lm 1.07 0.4 -0.2 sigma 0.05 0.05 0.02\n"
      "sense G r2 lm 9 9 2 sigma 0.05 0.05 0.02\n");
  ReplayReport report;
  auto rec = replay(net, {}, {}, &report);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  ASSERT_EQ(report.sensings.size(), 2u);
  const double k2 = chi2_quantile(0.99, 3);
  const auto& s1 = report.sensings[0];
  EXPECT_EQ(s1.name, "S1");  // alone: nothing merged with it
  EXPECT_EQ(s1.line, 4);
  EXPECT_EQ(s1.merged, 1);
  EXPECT_TRUE(s1.applied);
  EXPECT_NEAR(s1.distance_squared, own_d2(net.at(3).at), 1e-9);
  const auto& g = report.sensings[1];
  EXPECT_EQ(g.name, "G");
  EXPECT_EQ(g.line, 5);
  EXPECT_EQ(g.at, 4);
  EXPECT_FALSE(g.applied);
  EXPECT_NEAR(g.distance_squared, own_d2(net.at(4).at), 1e-9 * own_d2(net.at(4).at));
  EXPECT_GT(g.distance_squared, k2);
  EXPECT_NEAR(g.threshold, k2, 1e-12);
  // The map is the one of the log with S1 and without G.
  auto alone = replay(sensed_log("sense S1 r2 lm 1.07 0.4 -0.2 sigma 0.05 0.05 0.02\n"));
  ASSERT_TRUE(alone.ok());
  const FrameId r2 = *rec->network().find_frame("r2"), lm = *rec->network().find_frame("lm");
  const AT2 a = rec->relative(r2, lm).value(), b = alone->relative(r2, lm).value();
  EXPECT_LT(pose_gap(a.mean, b.mean), 1e-12);
  EXPECT_LT((a.cov - b.cov).norm(), 1e-12);
}

TEST(Sensing, SensingsThatPassAloneButDisagreeAreRejectedTogether) {
  // Under a vague prediction (the landmark known to ±3 m), two sensings 4 m apart each pass
  // their own gates, and their merge passes too; but at their own σ of 5 cm they cannot both be
  // right, and which is cannot be told: the map keeps neither.
  const std::string text =
      "at A w r1 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at B r1 r2 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at L w lm 3 1 0 sigma 3 3 0.05\n"
      "sense P r2 lm -0.9 -1.5 -0.2 sigma 0.05 0.05 0.02\n"
      "sense Q r2 lm 3.1 -1.5 -0.2 sigma 0.05 0.05 0.02\n";
  auto r = io::parse_network(text, "apart.atn");
  ASSERT_TRUE(r.ok()) << r.error().message;
  const auto& net = std::get<io::Loaded<Pose2>>(r.value()).network;
  // The independent prediction and each gate, written out.
  const AT2 pred = compound(reverse(compound(net.at(0).at, net.at(1).at)), net.at(2).at);
  const double k2 = chi2_quantile(0.99, 3);
  auto d2_of = [&](const AT2& z) {
    const Eigen::Vector3d v = minus(z.mean, pred.mean);
    return v.dot((pred.cov + z.cov).ldlt().solve(v));
  };
  ASSERT_LT(d2_of(net.at(3).at), k2);  // each passes alone
  ASSERT_LT(d2_of(net.at(4).at), k2);
  const AT2 z = merge(net.at(3).at, net.at(4).at).value();
  ASSERT_LT(d2_of(z), k2);  // and so does their merge
  // Their agreement: each one's difference from the merge in its own covariance, χ²(3).
  double agree = 0.0;
  for (int k : {3, 4}) {
    const Eigen::Vector3d v = minus(net.at(k).at.mean, z.mean);
    agree += v.dot(net.at(k).at.cov.ldlt().solve(v));
  }
  ASSERT_GT(agree, k2);
  ReplayReport report;
  auto rec = replay(net, {}, {}, &report);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  ASSERT_EQ(report.sensings.size(), 1u);
  const auto& o = report.sensings[0];
  EXPECT_EQ(o.name, "P+1");
  EXPECT_EQ(o.merged, 2);
  EXPECT_FALSE(o.applied);
  EXPECT_NEAR(o.distance_squared, agree, 1e-9 * agree);
  EXPECT_NEAR(o.threshold, k2, 1e-12);
  EXPECT_NE(o.note.find("disagree with each other"), std::string::npos) << o.note;
  EXPECT_EQ(rec->network().at_count(), 3);
  // Two that agree (2 cm apart) are merged and applied.
  const std::string close_text = text.substr(0, text.find("sense P")) +
                                 "sense P r2 lm 1.07 0.4 -0.2 sigma 0.05 0.05 0.02\n"
                                 "sense Q r2 lm 1.09 0.4 -0.2 sigma 0.05 0.05 0.02\n";
  auto c = io::parse_network(close_text, "close.atn");
  ASSERT_TRUE(c.ok());
  ReplayReport close_report;
  ASSERT_TRUE(replay(std::get<io::Loaded<Pose2>>(c.value()).network, {}, {}, &close_report).ok());
  ASSERT_EQ(close_report.sensings.size(), 1u);
  EXPECT_TRUE(close_report.sensings[0].applied);
  EXPECT_EQ(close_report.sensings[0].name, "P+1");
}

TEST(Sensing, EachReportsEverySensingsOwnGate) {
  auto map = std::move(replay(sensed_log(""))).value();
  const FrameId r2 = *map.network().find_frame("r2"), lm = *map.network().find_frame("lm");
  const Network2 n = sensed_log(
      "sense S1 r2 lm 1.07 0.4 -0.2 sigma 0.05 0.05 0.02\n"
      "sense G r2 lm 9 9 2 sigma 0.05 0.05 0.02\n"
      "sense S2 r2 lm 1.05 0.43 -0.21 sigma 0.05 0.05 0.02\n");
  const std::vector<AT2> zs = {n.at(3).at, n.at(4).at, n.at(5).at};
  auto rep = map.sense(r2, lm, zs, 0.99);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  ASSERT_EQ(rep->each.size(), 3u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(rep->each[k].distance_squared, own_d2(zs[k]), 1e-9 * std::max(1.0, own_d2(zs[k])));
  EXPECT_TRUE(rep->each[0].accepted);
  EXPECT_FALSE(rep->each[1].accepted);
  EXPECT_TRUE(rep->each[2].accepted);
  EXPECT_EQ(rep->merged, 2);  // S1 ⊗ S2, without G
  EXPECT_TRUE(rep->agreement.accepted);
  EXPECT_NEAR(rep->agreement.threshold, chi2_quantile(0.99, 3), 1e-12);
  EXPECT_TRUE(rep->applied);
  const AT2 z = merge(zs[0], zs[2]).value();
  EXPECT_NEAR(rep->gate.distance_squared, own_d2(z), 1e-9);
}

TEST(Sensing, APolarGlitchBesideAGoodRangeBearingIsRejectedAlone) {
  const Network2 net = sensed_log(
      "sense_polar P1 r2 lm 1.14 0.36 sigma 0.05 0.02\n"
      "sense_polar G r2 lm 4.0 -2.0 sigma 0.05 0.02\n");
  ASSERT_EQ(net.polar_sensings().size(), 2u);
  // The prediction of (range, bearing) and its covariance by a central-difference Jacobian of
  // the polar map at the compounded r2 → lm, written here.
  const Network2 n = sensed_log("");
  const AT2 pred = compound(reverse(compound(n.at(0).at, n.at(1).at)), n.at(2).at);
  auto polar = [](const Eigen::Vector2d& t) {
    return Eigen::Vector2d(t.norm(), std::atan2(t.y(), t.x()));
  };
  const Eigen::Vector2d t(pred.mean.x, pred.mean.y);
  Eigen::Matrix2d H;
  for (int c = 0; c < 2; ++c) {
    Eigen::Vector2d dt = Eigen::Vector2d::Zero();
    dt(c) = 1e-6;
    H.col(c) = (polar(t + dt) - polar(t - dt)) / 2e-6;
  }
  auto d2_of = [&](const PolarRecord& p) {
    Eigen::Vector2d v = p.z - polar(t);
    v(1) = wrap_angle(v(1));
    const Eigen::Matrix2d S = H * pred.cov.topLeftCorner<2, 2>() * H.transpose() + p.cov;
    return v.dot(S.ldlt().solve(v));
  };
  ReplayReport report;
  auto rec = replay(net, {}, {}, &report);
  ASSERT_TRUE(rec.ok()) << rec.error().message;
  ASSERT_EQ(report.sensings.size(), 2u);
  EXPECT_EQ(report.sensings[0].name, "P1");
  EXPECT_TRUE(report.sensings[0].applied);
  EXPECT_EQ(report.sensings[0].merged, 1);
  EXPECT_NEAR(report.sensings[0].distance_squared, d2_of(net.polar_sensings()[0]), 1e-6);
  EXPECT_EQ(report.sensings[1].name, "G");
  EXPECT_EQ(report.sensings[1].line, 5);
  EXPECT_FALSE(report.sensings[1].applied);
  const double g = d2_of(net.polar_sensings()[1]);
  EXPECT_NEAR(report.sensings[1].distance_squared, g, 1e-6 * g);
  EXPECT_GT(g, chi2_quantile(0.99, 2));
}

}  // namespace
}  // namespace atnet::graph
