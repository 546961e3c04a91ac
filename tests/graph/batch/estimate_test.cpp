#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/simulate.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "atnet/covariance.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/io/network_io.hpp"
#include "support/networks.hpp"
#include "support/shared_data.hpp"

namespace atnet::graph {
namespace {

void expect_same(const AT2& a, const AT2& b, double tol) {
  EXPECT_LT(minus(a.mean, b.mean).norm(), tol)
      << a.mean.vector().transpose() << " vs " << b.mean.vector().transpose();
  EXPECT_LT((a.cov - b.cov).norm(), tol * std::max(1.0, b.cov.norm())) << a.cov << "\nvs\n"
                                                                       << b.cov;
}

// The Wheatstone bridge of Fig. 3 with exactly known rotations (consistent around both loops)
// and full translation covariances.
Network2 bridge(bool isotropic) {
  Network2 n;
  const Pose2 w(0, 0, 0), t(2.0, 0.5, 0.3), u(2.4, -2.1, -0.8), v(3.7, -0.8, -0.2);
  const std::vector<std::pair<const char*, Pose2>> frames = {
      {"w", w}, {"t", t}, {"u", u}, {"v", v}};
  for (const auto& [name, p] : frames) n.add_frame(name);
  Rng rng(3);
  auto at = [&](const char* name, int i, int j, double scale) {
    const Pose2 truth = between(frames[i].second, frames[j].second);
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    if (isotropic) {
      C.topLeftCorner<2, 2>() = scale * Eigen::Matrix2d::Identity();
    } else {
      Eigen::Matrix2d L;
      L << rng.normal(), 0, rng.normal(), rng.normal();
      C.topLeftCorner<2, 2>() = scale * (L * L.transpose() + 0.3 * Eigen::Matrix2d::Identity());
    }
    // Noisy translation, exact rotation.
    const Pose2 m(truth.x + 0.05 * rng.normal(), truth.y + 0.05 * rng.normal(), truth.theta());
    n.add_at(name, i, j, AT2{m, C}).value();
  };
  at("A", 0, 1, 0.01);
  at("B", 0, 3, 0.04);
  at("C", 1, 3, 0.02);
  at("D", 1, 2, 0.03);
  at("E", 2, 3, 0.015);
  return n;
}

AT2 global_relative(const Network2& n, FrameId a, FrameId b, std::vector<FrameId> ref = {}) {
  EstimateOptions o;
  o.reference = ref;
  auto e = estimate(n, o);
  EXPECT_TRUE(e.ok()) << e.error().message;
  auto m = Marginals<Pose2>::compute(n, e.value());
  EXPECT_TRUE(m.ok()) << m.error().message;
  auto r = m->relative(a, b);
  EXPECT_TRUE(r.ok());
  return r.value();
}

TEST(Estimate, NoAngularErrorEqualsTheReducerOnSeriesParallelPairs) {
  const Network2 n = bridge(false);
  auto e = estimate(n);
  ASSERT_TRUE(e.ok()) << e.error().message;
  EXPECT_EQ(e->reason, StopReason::kLinear);
  // t → v is series-parallel: (A^R ⊕ B) ⊗ C ⊗ (D ⊕ E).
  const auto red = reduce(n, 1, 3);
  ASSERT_TRUE(red.ok());
  ASSERT_EQ(red->kind, ReductionKind::kSeriesParallel);
  expect_same(global_relative(n, 1, 3), red->at, 1e-9);
  // And with the reference elsewhere.
  expect_same(global_relative(n, 1, 3, {2}), red->at, 1e-9);
}

TEST(Estimate, WheatstoneBridgeEqualsDeltaYInTheScalarCase) {
  const Network2 n = bridge(true);
  const auto red = reduce(n, 0, 2);
  ASSERT_TRUE(red.ok());
  ASSERT_EQ(red->kind, ReductionKind::kDeltaY);
  expect_same(global_relative(n, 0, 2), red->at, 1e-9);
}

TEST(Estimate, WithAngularErrorTheReducerIsCloseAndTheDifferenceIsReported) {
  auto r = io::read_network(std::string(ATNET_DATA_DIR) + "/fig3.atn");
  const Network2& n = std::get<io::Loaded<Pose2>>(r.value()).network;
  const auto red = reduce(n, 1, 3);
  const AT2 g = global_relative(n, 1, 3);
  const double mean_gap = minus(red->at.mean, g.mean).norm();
  const double cov_gap = (red->at.cov - g.cov).norm() / g.cov.norm();
  std::printf(
      "[ info ] fig3 t->v with angular error: reducer vs global mean gap %.3g, covariance gap %.3g "
      "(relative)\n",
      mean_gap, cov_gap);
  EXPECT_LT(mean_gap, 0.1 * std::sqrt(g.cov.trace()));
  EXPECT_LT(cov_gap, 0.05);
}

TEST(Estimate, ErrorsNameTheFrames) {
  Network2 n = bridge(false);
  n.add_frame("island");
  n.add_frame("island2");
  n.add_at("Z", 4, 5, AT2{Pose2(1, 0, 0), Eigen::Matrix3d::Identity()}).value();
  auto e = estimate(n);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("island"), std::string::npos) << e.error().message;
  EXPECT_NE(e.error().message.find("not connected"), std::string::npos);
  // A singular covariance outside the linear case.
  Network2 m;
  m.add_frame("a");
  m.add_frame("b");
  Eigen::Matrix3d C = Eigen::Matrix3d::Identity();
  C(0, 0) = 0.0;
  m.add_at("X", 0, 1, AT2{Pose2(1, 0, 0), C}).value();
  auto s = estimate(m);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("'X'"), std::string::npos) << s.error().message;
  EXPECT_FALSE(estimate(Network2{}).ok());
  // Conflicting exact rotations around a loop.
  Network2 k = bridge(false);
  k.ats()[4].at.mean =
      Pose2(k.ats()[4].at.mean.x, k.ats()[4].at.mean.y, k.ats()[4].at.mean.theta() + 0.01);
  auto c = estimate(k);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().message.find("rotation"), std::string::npos) << c.error().message;
}

template <class Pose>
void converges_from_every_start() {
  test::SyntheticOptions so;
  so.frames = 60;
  so.loop_closures = 20;
  const auto s = test::synthetic_network<Pose>(so);
  double best = std::numeric_limits<double>::infinity();
  std::vector<double> finals;
  for (auto init :
       {Initialisation::kFile, Initialisation::kSpanningTree, Initialisation::kChordal}) {
    for (auto alg : {Algorithm::kGaussNewton, Algorithm::kLevenbergMarquardt}) {
      EstimateOptions o;
      o.initialisation = init;
      o.algorithm = alg;
      auto e = estimate(s.network, o);
      ASSERT_TRUE(e.ok()) << e.error().message;
      EXPECT_TRUE(e->converged()) << e->message;
      EXPECT_LE(e->chi2_final, e->chi2_initial * (1 + 1e-12));
      finals.push_back(e->chi2_final);
      best = std::min(best, e->chi2_final);
    }
  }
  for (double f : finals) EXPECT_NEAR(f, best, 1e-6 * best);
  // The optimum is below the χ² at the truth (which is a sample of a χ² variable).
  std::vector<Pose> truth = s.truth;
  EXPECT_LT(best, chi2(s.network, truth));
}

TEST(Estimate, ConvergesFromEveryStart2D) { converges_from_every_start<Pose2>(); }
TEST(Estimate, ConvergesFromEveryStart3D) { converges_from_every_start<Pose3>(); }

// Without angular error the rotations are exact and χ² is over the translations (it was 0: the
// ATs' singular covariances dropped out). A loop of A ⊕ B against C, closed form: the optimum's
// χ² is rᵀ (Σ_A + Σ_B + Σ_C)⁻¹ r for the loop's misclosure r.
TEST(Estimate, Chi2WithoutAngularErrorIsOverTheTranslations) {
  Network2 n;
  const FrameId a = n.frame_id("a"), b = n.frame_id("b"), c = n.frame_id("c");
  const Eigen::Matrix3d C = Eigen::Vector3d(0.01, 0.04, 0.0).asDiagonal();
  n.add_at("A", a, b, AT2{Pose2(1, 0, 0), C}).value();
  n.add_at("B", b, c, AT2{Pose2(1, 0, 0), C}).value();
  n.add_at("C", a, c, AT2{Pose2(2.3, 0.1, 0), C}).value();
  auto e = estimate(n);
  ASSERT_TRUE(e.ok()) << e.error().message;
  EXPECT_EQ(e->reason, StopReason::kLinear);
  const double rx = 0.3, ry = 0.1;
  EXPECT_NEAR(e->chi2_final, rx * rx / 0.03 + ry * ry / 0.12, 1e-12);
  EXPECT_NEAR(chi2(n, e->poses), e->chi2_final, 0);
}

// ---- the chordal start against a dense computation of the same relaxation ------------------
// The rotations: minimise Σ w ‖R_j − R_i R_Z‖²_F over unconstrained d×d matrices (frame 0
// fixed), each AT weighted by a third (2-D: all) of its rotation information's trace, C⁻¹'s
// rotation block; then each matrix projected onto the nearest rotation (SVD, determinant +1).
// The translations, with those rotations fixed: minimise Σ ‖R_iᵀ(t_j − t_i) − t_Z‖² weighted by
// the information's translation block (C⁻¹'s, in the AT's own frame). Solved here densely,
// without the estimator's sparse systems or its weights' code.
template <class Pose>
void chordal_start_is_the_dense_relaxation(const Network<Pose>& net) {
  constexpr int D = Pose::kDof, d = D == 3 ? 2 : 3;
  using R = Eigen::Matrix<double, d, d>;
  const int n = net.frame_count() - 1;  // frame 0 is the reference
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(d * n, d * n), Brot = Eigen::MatrixXd::Zero(d * n, d);
  const R R0 = net.frame(0).initial.value_or(Pose()).rotation();
  for (const auto& e : net.ats()) {
    const typename Pose::Covariance W = e.at.cov.inverse();
    const double w = W.template bottomRightCorner<D - d, D - d>().trace() / (D - d);
    const R Rz = e.at.mean.rotation();
    const int i = e.from - 1, j = e.to - 1;  // residual Y_j − R_zᵀ Y_i with Y = Rᵀ
    if (i >= 0) A.block<d, d>(d * i, d * i) += w * R::Identity();
    if (j >= 0) A.block<d, d>(d * j, d * j) += w * R::Identity();
    if (i >= 0 && j >= 0) {
      A.block<d, d>(d * i, d * j) -= w * Rz;
      A.block<d, d>(d * j, d * i) -= w * Rz.transpose();
    }
    if (i < 0) Brot.block<d, d>(d * j, 0) += w * Rz.transpose() * R0.transpose();
    if (j < 0) Brot.block<d, d>(d * i, 0) += w * Rz * R0.transpose();
  }
  const Eigen::MatrixXd Y = A.ldlt().solve(Brot);
  std::vector<R> rot(net.frame_count(), R0);
  for (int f = 1; f < net.frame_count(); ++f) {
    const R M = Y.block<d, d>(d * (f - 1), 0).transpose();
    Eigen::JacobiSVD<R> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
    R S = R::Identity();
    S(d - 1, d - 1) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    rot[f] = svd.matrixU() * S * svd.matrixV().transpose();
  }
  using T = Eigen::Matrix<double, d, 1>;
  const T t0 = net.frame(0).initial.value_or(Pose()).translation();
  Eigen::MatrixXd At = Eigen::MatrixXd::Zero(d * n, d * n);
  Eigen::VectorXd bt = Eigen::VectorXd::Zero(d * n);
  for (const auto& e : net.ats()) {
    const typename Pose::Covariance W = e.at.cov.inverse();
    const R Om = W.template topLeftCorner<d, d>();
    const R Ri = rot[e.from];
    const T tz = e.at.mean.translation();
    const int i = e.from - 1, j = e.to - 1;  // r = R_iᵀ t_j − R_iᵀ t_i − t_Z
    T c = tz;
    if (i < 0) c += Ri.transpose() * t0;
    if (j < 0) c -= Ri.transpose() * t0;
    const R Ji = -Ri.transpose(), Jj = Ri.transpose();
    if (i >= 0) {
      At.block<d, d>(d * i, d * i) += Ji.transpose() * Om * Ji;
      bt.segment<d>(d * i) += Ji.transpose() * Om * c;
    }
    if (j >= 0) {
      At.block<d, d>(d * j, d * j) += Jj.transpose() * Om * Jj;
      bt.segment<d>(d * j) += Jj.transpose() * Om * c;
    }
    if (i >= 0 && j >= 0) {
      At.block<d, d>(d * i, d * j) += Ji.transpose() * Om * Jj;
      At.block<d, d>(d * j, d * i) += Jj.transpose() * Om * Ji;
    }
  }
  const Eigen::VectorXd t = At.ldlt().solve(bt);
  auto start = initial_values(net, {0}, Initialisation::kChordal);
  ASSERT_TRUE(start.ok()) << start.error().message;
  double rot_gap = 0.0, t_gap = 0.0;
  for (int f = 1; f < net.frame_count(); ++f) {
    rot_gap = std::max(rot_gap, (start.value()[f].rotation() - rot[f]).norm());
    t_gap = std::max(t_gap, (start.value()[f].translation() - t.segment<d>(d * (f - 1))).norm());
  }
  EXPECT_LT(rot_gap, 1e-9);
  EXPECT_LT(t_gap, 1e-8 * (1.0 + t.norm()));
  // And the start is not the answer: the test can tell a start from the optimum.
  auto opt = estimate(net);
  ASSERT_TRUE(opt.ok());
  double moved = 0.0;
  for (int f = 1; f < net.frame_count(); ++f)
    moved = std::max(moved, (opt->poses[f].translation() - t.segment<d>(d * (f - 1))).norm());
  EXPECT_GT(moved, 1e-4);
}

TEST(Estimate, ChordalStartIsTheDenseRelaxationWithTheInformationsWeights) {
  test::SyntheticOptions so;
  so.frames = 60;
  so.loop_closures = 25;
  so.sigma = 0.1;
  // Correlated covariances (the synthetic ATs' own) and weights that differ from AT to AT.
  chordal_start_is_the_dense_relaxation(test::synthetic_network<Pose2>(so).network);
  chordal_start_is_the_dense_relaxation(test::synthetic_network<Pose3>(so).network);
  // An offset, rotated reference frame: the start keeps it.
  auto s = test::synthetic_network<Pose2>(so);
  s.network.frames()[0].initial = Pose2(3.0, -1.0, 2.5);
  chordal_start_is_the_dense_relaxation(s.network);
  auto s3 = test::synthetic_network<Pose3>(so);
  s3.network.frames()[0].initial =
      Pose3(Eigen::Vector3d(1, 2, 3), Eigen::Quaterniond(Eigen::AngleAxisd(2.0, Eigen::Vector3d(1, -1, 2).normalized())));
  chordal_start_is_the_dense_relaxation(s3.network);
}

// ---- Levenberg-Marquardt's gain ratio and damping rule ------------------------------------
// ρ = actual / predicted decrease of χ². Two closed-form limits: (1) with a huge λ the step is a
// tiny gradient step and both decreases are 2gᵀD⁻¹g/λ to first order, so ρ → 1 whatever the
// problem; (2) on a network whose ATs agree exactly (zero residual at the truth), started near
// the truth, the Gauss-Newton model is the true second-order expansion, so ρ = 1 + O(|δ|) for
// every λ — the damping term λδᵀDδ included. And the rule: accepted iff ρ > 0, then
// λ ← λ·max(1/3, 1 − (2ρ − 1)³); rejected: λ ← λ·ν, ν doubling.
template <class Pose>
void gain_ratio_limits() {
  test::SyntheticOptions so;
  so.frames = 40;
  so.loop_closures = 15;
  auto s = test::synthetic_network<Pose>(so);
  auto run = [](const Network<Pose>& net, double lambda0, Initialisation init) {
    EstimateOptions o;
    o.algorithm = Algorithm::kLevenbergMarquardt;
    o.initialisation = init;
    o.initial_damping = lambda0;
    o.max_iterations = 30;
    std::vector<IterationReport> reports;
    o.on_iteration = [&](const IterationReport& r) { reports.push_back(r); };
    auto e = estimate(net, o);
    EXPECT_TRUE(e.ok()) << e.error().message;
    return std::make_pair(reports, e.ok() ? e->chi2_initial : 0.0);
  };
  // The rule, attempt by attempt; returns the smallest gain ratio of an accepted step.
  auto follows_the_rule = [](const std::vector<IterationReport>& r, double lambda, double last) {
    double nu = 2.0, smallest = 1e300;
    for (const auto& a : r) {
      SCOPED_TRACE(a.iteration);
      if (a.accepted) {
        EXPECT_GT(a.gain_ratio, 0.0);
        smallest = std::min(smallest, a.gain_ratio);
        lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * a.gain_ratio - 1.0, 3));
        nu = 2.0;
        EXPECT_LT(a.chi2, last);
        last = a.chi2;
      } else {
        EXPECT_FALSE(a.gain_ratio > 0.0);
        lambda *= nu;
        nu *= 2.0;
      }
      EXPECT_NEAR(a.lambda, lambda, 1e-12 * lambda);
    }
    return smallest;
  };
  // (1) A huge damping, from the spanning tree (far from the optimum).
  {
    const auto [r, chi2_0] = run(s.network, 1e8, Initialisation::kSpanningTree);
    ASSERT_FALSE(r.empty());
    EXPECT_NEAR(r[0].gain_ratio, 1.0, 1e-4);
    EXPECT_TRUE(r[0].accepted);
    EXPECT_LT(r[0].chi2, chi2_0);
    follows_the_rule(r, 1e8, chi2_0);
  }
  // (1b) A strongly nonlinear start (14° of heading noise per step, the file's dead-reckoned
  // poses): steps whose gain ratio is far from 1, where the rule's shape (the cube) matters.
  if constexpr (Pose::kDof == 3) {
    ManhattanOptions mo;
    mo.poses = 300;
    mo.seed = 2;
    mo.sigma = {0.05, 0.05, 0.25};
    const auto w = manhattan_world(mo);
    ASSERT_TRUE(w.ok());
    const auto [r, chi2_0] = run(w->network, 1e-4, Initialisation::kFile);
    ASSERT_FALSE(r.empty());
    EXPECT_LT(follows_the_rule(r, 1e-4, chi2_0), 0.7) << "no step exercised the update's shape";
  }
  // (2) Zero residual at the truth, a start 0.01 off: ρ ≈ 1 at small, moderate and large λ.
  Network<Pose> exact = s.network;
  for (auto& e : exact.ats()) e.at.mean = between(s.truth[e.from], s.truth[e.to]);
  Rng rng(4);
  for (FrameId f = 0; f < exact.frame_count(); ++f) {
    typename Pose::Tangent v;
    for (int c = 0; c < Pose::kDof; ++c) v(c) = f == 0 ? 0.0 : 0.01 * rng.normal();
    exact.frames()[f].initial = plus(s.truth[f], v);
  }
  for (double lambda0 : {1e-4, 1.0, 1e3}) {
    SCOPED_TRACE(lambda0);
    const auto [r, chi2_0] = run(exact, lambda0, Initialisation::kFile);
    ASSERT_FALSE(r.empty());
    EXPECT_TRUE(r[0].accepted);
    EXPECT_NEAR(r[0].gain_ratio, 1.0, 0.05);
    EXPECT_LT(r[0].chi2, chi2_0);
  }
}

TEST(Estimate, LevenbergMarquardtGainRatioMeetsItsClosedFormLimits2D) { gain_ratio_limits<Pose2>(); }
TEST(Estimate, LevenbergMarquardtGainRatioMeetsItsClosedFormLimits3D) { gain_ratio_limits<Pose3>(); }

TEST(Estimate, IterationLimitIsReported) {
  const auto s = test::synthetic_network<Pose2>({});
  EstimateOptions o;
  o.max_iterations = 1;
  o.initialisation = Initialisation::kSpanningTree;
  auto e = estimate(s.network, o);
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->reason, StopReason::kIterationLimit);
  EXPECT_EQ(e->iterations, 1);
}

TEST(Estimate, RobustLossesResistAWrongLoopClosure) {
  test::SyntheticOptions so;
  so.frames = 80;
  so.loop_closures = 25;
  auto s = test::synthetic_network<Pose2>(so);
  // A wrong loop closure: claims frames 10 and 60 are 1 m apart.
  s.network.add_at("wrong", 10, 60, AT2{Pose2(1.0, 0.0, 0.0), 0.0025 * Eigen::Matrix3d::Identity()})
      .value();
  auto error_to_truth = [&](RobustLoss loss) {
    EstimateOptions o;
    o.loss = loss;
    o.loss_scale = 3.0;
    o.max_iterations = 200;
    auto e = estimate(s.network, o);
    EXPECT_TRUE(e.ok());
    double sum = 0.0;
    for (int f = 0; f < so.frames; ++f) sum += minus(e->poses[f], s.truth[f]).head<2>().norm();
    return sum / so.frames;
  };
  const double none = error_to_truth(RobustLoss::kNone);
  const double huber = error_to_truth(RobustLoss::kHuber);
  const double cauchy = error_to_truth(RobustLoss::kCauchy);
  std::printf(
      "[ info ] mean position error with a wrong loop closure: none %.3g, Huber %.3g, Cauchy "
      "%.3g\n",
      none, huber, cauchy);
  EXPECT_LT(huber, 0.7 * none);
  EXPECT_LT(cauchy, 0.5 * none);
}

// g2o's optimum on real logs, from g2o runs on this kind of machine (g2o_cli GN, -guess where the
// file's start is a local minimum; the figures of issue #13, to g2o's printed precision). With
// tight tolerances atnet must reach the same χ² (1e-6 relative, two-sided: a bug that scales
// the information down would lower χ² and fail too). Logs whose g2o figure has fewer digits
// are cross-checked against Ceres in ceres_tests instead.
TEST(EstimateSharedData, ReachesG2osChi2) {
  if (test::shared_data_dir().empty())
    GTEST_SKIP() << "../shared/data not found: skipping the real-log χ² checks";
  struct Case {
    const char* file;
    double g2o_chi2;
    Initialisation init;
  };
  const Case cases[] = {
      {"2d/MIT.g2o", 41.163269, Initialisation::kChordal},
      {"3d/sphere2500.g2o", 727.149472, Initialisation::kFile},
      {"3d/torus3D.g2o", 14574.746, Initialisation::kChordal},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.file);
    const std::string path = test::shared_file(c.file);
    if (path.empty()) continue;
    auto r = io::read_network(path);
    ASSERT_TRUE(r.ok()) << r.error().message;
    std::visit(
        [&](const auto& l) {
          EstimateOptions o;
          o.initialisation = c.init;
          o.relative_chi2_tolerance = 1e-14;
          o.step_tolerance = 1e-12;
          auto e = estimate(l.network, o);
          ASSERT_TRUE(e.ok()) << e.error().message;
          EXPECT_TRUE(e->converged()) << e->message;
          EXPECT_NEAR(e->chi2_final, c.g2o_chi2, 1e-6 * c.g2o_chi2) << e->chi2_final;
          std::printf("[ info ] %-20s χ² %.7f (g2o %.9g), %d iterations\n", c.file, e->chi2_final,
                      c.g2o_chi2, e->iterations);
        },
        r.value());
  }
}

// The factorisation's threads split the elimination tree, never an operation: one thread and two
// give bitwise the same poses, with the default options, on real logs large enough for two.
TEST(EstimateSharedData, OneOrTwoThreadsGiveBitwiseTheSameAnswer) {
  if (test::shared_data_dir().empty())
    GTEST_SKIP() << "../shared/data not found: skipping the thread check on real logs";
  for (const char* file : {"2d/city10000.g2o", "3d/sphere2500.g2o"}) {
    SCOPED_TRACE(file);
    const std::string path = test::shared_file(file);
    if (path.empty()) continue;
    auto r = io::read_network(path);
    ASSERT_TRUE(r.ok()) << r.error().message;
    std::visit(
        [&](const auto& l) {
          EstimateOptions one, two;
          one.threads = 1;
          two.threads = 2;
          auto a = estimate(l.network, one);
          auto b = estimate(l.network, two);
          ASSERT_TRUE(a.ok() && b.ok());
          EXPECT_EQ(a->iterations, b->iterations);
          EXPECT_EQ(a->chi2_final, b->chi2_final);
          double gap = 0.0;
          for (FrameId f = 0; f < l.network.frame_count(); ++f)
            gap = std::max(gap, minus(a->poses[f], b->poses[f]).cwiseAbs().maxCoeff());
          EXPECT_EQ(gap, 0.0);
        },
        r.value());
  }
}

}  // namespace
}  // namespace atnet::graph

namespace atnet::graph {
namespace {

TEST(EstimateEdgeCases, AChainOfAHundredThousandAts) {
  const int N = 100000;
  Network2 n;
  n.reserve(N + 1, N);
  n.add_frame("0");
  Eigen::Matrix3d C;
  C << 1e-4, 2e-5, 0, 2e-5, 1e-4, 1e-6, 0, 1e-6, 1e-6;
  std::vector<AT2> chain;
  for (int i = 1; i <= N; ++i) {
    n.add_frame(std::to_string(i));
    const AT2 step{Pose2(0.1, 0.0, 1e-4 * ((i % 7) - 3)), C};
    n.add_at("", i - 1, i, step).value();
    if (i > N - 20) chain.push_back(step);
  }
  auto e = estimate(n);
  ASSERT_TRUE(e.ok()) << e.error().message;
  EXPECT_TRUE(e->converged());
  EXPECT_LT(e->chi2_final, 1e-12);
  // The last 20 links: the global relative AT equals their compounding (a chain is a tree).
  // Far from the reference the global covariances are huge and the relative one is their small
  // difference, so the pair is queried with the reference next to it (gauge invariance).
  EstimateOptions near;
  near.reference = {N - 20};
  auto e2 = estimate(n, near);
  auto m = Marginals<Pose2>::compute(n, e2.value());
  ASSERT_TRUE(m.ok());
  const AT2 g = m->relative(N - 20, N).value();
  const AT2 c = compound_chain<Pose2>(chain);
  EXPECT_LT(minus(g.mean, c.mean).norm(), 1e-9);
  EXPECT_LT((g.cov - c.cov).norm(), 1e-9 * c.cov.norm());
}

TEST(EstimateEdgeCases, AnglesOfExactlyPi) {
  Network2 n;
  n.add_frame("a");
  n.add_frame("b");
  n.add_frame("c");
  const Eigen::Matrix3d C = Eigen::Vector3d(0.01, 0.01, 0.001).asDiagonal();
  n.add_at("P", 0, 1, AT2{Pose2(1, 0, M_PI), C}).value();
  n.add_at("Q", 0, 1, AT2{Pose2(1, 0, -M_PI), C}).value();  // the same rotation
  n.add_at("R", 1, 2, AT2{Pose2(1, 0, M_PI), C}).value();
  auto e = estimate(n);
  ASSERT_TRUE(e.ok());
  EXPECT_LT(e->chi2_final, 1e-20);
  EXPECT_NEAR(std::abs(e->poses[1].theta()), M_PI, 1e-12);
  EXPECT_NEAR(e->poses[2].theta(), 0.0, 1e-12);
  EXPECT_NEAR(e->poses[2].x, 0.0, 1e-12);
}

TEST(EstimateEdgeCases, NearSingularCovariances) {
  // 1e-12 next to 1e4 in one AT of a loop: still solved, and the pair answer matches the
  // reducer's (the loop is series-parallel).
  Network2 n;
  for (const char* f : {"a", "b", "c"}) n.add_frame(f);
  const Eigen::Matrix3d tight = Eigen::Vector3d(1e-12, 1e4, 1e-6).asDiagonal();
  const Eigen::Matrix3d loose = Eigen::Vector3d(0.01, 0.02, 0.001).asDiagonal();
  n.add_at("A", 0, 1, AT2{Pose2(1, 0.1, 0.2), tight}).value();
  n.add_at("B", 1, 2, AT2{Pose2(1, 0.2, 0.1), loose}).value();
  n.add_at("C", 0, 2, AT2{Pose2(1.9, 0.6, 0.29), loose}).value();
  // A condition number of 1e16 is beyond double-precision normal equations: a clear error that
  // names the AT and its frames; the reducer, which needs no inversion of it, still answers.
  auto e = estimate(n);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("'A' (a -> b)"), std::string::npos) << e.error().message;
  const auto r = reduce(n, 0, 2);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(check_covariance(r->at.cov).ok());
  // 1e-8 next to 1e2 (condition 1e10) is still solved, and agrees with the reducer to first order.
  n.ats()[0].at.cov = Eigen::Vector3d(1e-8, 1e2, 1e-6).asDiagonal();
  auto e2 = estimate(n);
  ASSERT_TRUE(e2.ok()) << e2.error().message;
  EXPECT_TRUE(e2->converged());
  auto m = Marginals<Pose2>::compute(n, e2.value());
  const AT2 g = m->relative(0, 2).value();
  const auto r2 = reduce(n, 0, 2);
  EXPECT_TRUE(check_covariance(g.cov).ok());
  EXPECT_LT(minus(g.mean, r2->at.mean).norm(), 1e-2);
  EXPECT_LT((g.cov - r2->at.cov).norm(), 5e-2 * r2->at.cov.norm());
}

}  // namespace
}  // namespace atnet::graph
