// The paper's sensing procedure (Section 6.2) on the recursive estimator, written against its
// public operations: the prediction is relative(), the update add() (an AT) or add_polar() (a
// range-bearing sensing), the plan the joint marginal of the frames involved.
#include <Eigen/Cholesky>
#include <algorithm>
#include <limits>

#include "atnet/angle.hpp"
#include "atnet/covariance.hpp"
#include "atnet/polar.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "batch/problem.hpp"
#include "recursive/recursive_models.hpp"

namespace atnet::graph {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// A pose as a vector for reports: (x, y, θ) or (x, y, z, qx, qy, qz, qw).
VectorXd pose_vector(const Pose2& p) { return p.vector(); }
VectorXd pose_vector(const Pose3& p) {
  VectorXd v(7);
  v << p.t, p.q.coeffs();
  return v;
}

Status check_gate_probability(double p) {
  if (!(p > 0.0 && p < 1.0)) return Error{"the gate probability must be in (0, 1)"};
  return {};
}

}  // namespace

template <class Pose>
Expected<FeasibilityReport<Pose>> RecursiveEstimator<Pose>::feasibility(FrameId sensor,
                                                                        FrameId object,
                                                                        const FieldOfView& fov,
                                                                        double confidence) const {
  auto rel = relative(sensor, object);
  if (!rel) return rel.error();
  const Eigen::Vector2d m = rel->mean.translation().template head<2>();
  const Eigen::Matrix2d C = rel->cov.template topLeftCorner<2, 2>();
  auto f = atnet::feasibility(m, C, fov, confidence);
  if (!f) return f.error();
  return FeasibilityReport<Pose>{rel.value(), f.value()};
}

template <class Pose>
Expected<SensingReport<Pose>> RecursiveEstimator<Pose>::sense(
    FrameId from, FrameId to, std::span<const ApproxTransform<Pose>> sensings,
    double gate_probability) {
  auto pred = relative(from, to);  // (checks both frames)
  if (!pred) return pred.error();
  if (sensings.empty()) return Error{"no sensings to merge"};
  if (Status s = check_gate_probability(gate_probability); !s) return Error{s.message()};
  for (std::size_t k = 0; k < sensings.size(); ++k) {
    if (Status s = check_covariance(sensings[k].cov); !s)
      return Error{"sensing " + std::to_string(k + 1) + ": " + s.message()};
    if (!is_finite(sensings[k].mean))
      return Error{"sensing " + std::to_string(k + 1) + ": the mean is not finite"};
  }
  SensingReport<Pose> rep;
  rep.predicted = pose_vector(pred->mean);
  // Each sensing gated alone first, so that one glitch does not take a good sensing with it;
  // those that pass are merged (Eqs. 8-10) and the merged one gated again (they may disagree
  // with each other while each is near the prediction).
  std::vector<ApproxTransform<Pose>> kept;
  for (const auto& z : sensings) {
    rep.each.push_back(detail::gate_innovation<Pose>(minus(z.mean, pred->mean), pred->cov + z.cov,
                                                     linear(), gate_probability));
    if (rep.each.back().accepted) kept.push_back(z);
  }
  const std::size_t alone = sensings.size() - kept.size();  // rejected on their own
  for (std::size_t k = 0; k < alone; ++k) count_rejected();
  if (kept.empty()) {
    rep.gate = rep.each.front();
    rep.observation = pose_vector(sensings.front().mean);
    rep.observation_cov = sensings.front().cov;
    rep.innovation_cov = pred->cov + sensings.front().cov;
    rep.step.kind = StepKind::kRejected;
    return rep;
  }
  auto merged = merge_all(std::span<const ApproxTransform<Pose>>(kept));
  if (!merged) return Error{"merging the sensings: " + merged.error().message};
  const ApproxTransform<Pose> z = merged.value();
  rep.merged = static_cast<int>(kept.size());
  rep.observation = pose_vector(z.mean);
  rep.observation_cov = z.cov;
  rep.innovation_cov = pred->cov + z.cov;
  {
    std::vector<VectorXd> nu;
    std::vector<MatrixXd> cov;
    for (const auto& k : kept) nu.push_back(minus(k.mean, z.mean)), cov.push_back(k.cov);
    rep.agreement = detail::agreement<Pose>(nu, cov, linear(), gate_probability);
  }
  rep.gate = detail::gate_innovation<Pose>(minus(z.mean, pred->mean), rep.innovation_cov,
                                           linear(), gate_probability);
  if (!rep.agreement.accepted || !rep.gate.accepted) {
    rep.step.kind = StepKind::kRejected;
    for (std::size_t k = 0; k < kept.size(); ++k) count_rejected();
    return rep;
  }
  const auto& map = network();
  auto step = add("sensing" + std::to_string(next_sensing()), map.frame(from).name,
                  map.frame(to).name, z);
  if (!step) return step.error();
  rep.applied = true;
  rep.step = step.value();
  return rep;
}

template <class Pose>
Expected<SensingReport<Pose>> RecursiveEstimator<Pose>::sense_polar(
    FrameId from, FrameId to, std::span<const PolarSensing> sensings, double gate_probability) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  auto pred = relative(from, to);  // (checks both frames)
  if (!pred) return pred.error();
  if (from == to) return Error{"a polar sensing relates two different frames"};
  if (sensings.empty()) return Error{"no sensings to merge"};
  if (Status s = check_gate_probability(gate_probability); !s) return Error{s.message()};
  if (linear()) return Error{detail::kPolarInLinearMap};
  for (const auto& s : sensings)
    if (Status st = detail::check_polar_sensing<Pose>(s); !st) return Error{st.message()};
  MatrixXd H;
  const VectorXd h = polar_of(VectorXd(pred->mean.translation()), &H);
  const MatrixXd P = H * pred->cov.template topLeftCorner<kT, kT>() * H.transpose();
  SensingReport<Pose> rep;
  rep.predicted = h;
  // Each gated alone, then the ones that pass merged in polar coordinates (Eqs. 8-10 on
  // vectors, bearings wrapped) and the merged one gated again, as sense() does.
  std::vector<const PolarSensing*> kept;
  for (const auto& s : sensings) {
    rep.each.push_back(chi2_gate(detail::polar_difference(s.z, h), P + s.cov, gate_probability));
    if (rep.each.back().accepted) kept.push_back(&s);
  }
  for (std::size_t k = 0; k < sensings.size() - kept.size(); ++k) count_rejected();
  if (kept.empty()) {
    rep.gate = rep.each.front();
    rep.observation = sensings.front().z;
    rep.observation_cov = sensings.front().cov;
    rep.innovation_cov = P + sensings.front().cov;
    rep.step.kind = StepKind::kRejected;
    return rep;
  }
  VectorXd z = kept.front()->z;
  MatrixXd C = kept.front()->cov;
  for (std::size_t k = 1; k < kept.size(); ++k) {
    const auto& s = *kept[k];
    const Eigen::LLT<MatrixXd> sum(C + s.cov);
    const MatrixXd K = sum.solve(C).transpose();  // C (C + C₂)⁻¹
    z = z + K * detail::polar_difference(s.z, z);
    for (int i = 1; i < kT; ++i) z(i) = wrap_angle(z(i));
    C = symmetrized(MatrixXd(C - K * C));
  }
  rep.merged = static_cast<int>(kept.size());
  rep.observation = z;
  rep.observation_cov = C;
  rep.innovation_cov = P + C;
  {
    std::vector<VectorXd> nu;
    std::vector<MatrixXd> cov;
    for (const auto* k : kept) nu.push_back(detail::polar_difference(k->z, z)), cov.push_back(k->cov);
    rep.agreement = detail::agreement<Pose>(nu, cov, /*linear=*/false, gate_probability);
  }
  rep.gate = chi2_gate(detail::polar_difference(z, h), rep.innovation_cov, gate_probability);
  if (!rep.agreement.accepted || !rep.gate.accepted) {
    rep.step.kind = StepKind::kRejected;
    for (std::size_t k = 0; k < kept.size(); ++k) count_rejected();
    return rep;
  }
  auto step = add_polar(from, to, PolarSensing{z, C});
  if (!step) return step.error();
  rep.step = step.value();
  rep.applied = true;
  return rep;
}

template <class Pose>
Expected<Plan<Pose>> RecursiveEstimator<Pose>::plan(FrameId i, FrameId j,
                                                    const Covariance& sensing_cov, FrameId a,
                                                    FrameId b,
                                                    const std::optional<Polygon>& region) const {
  constexpr int B = Pose::kDof, kT = B == 3 ? 2 : 3;
  if (region) {
    if (Status s = check_convex_polygon(*region); !s) return Error{"region: " + s.message()};
  }
  std::vector<FrameId> S;
  for (FrameId f : {a, b, i, j})
    if (std::find(S.begin(), S.end(), f) == S.end()) S.push_back(f);
  auto joint = joint_marginal(S);  // (checks the frames)
  if (!joint) return joint.error();
  if (i == j) return Error{"a proposed sensing relates two different frames"};
  if (Status s = check_covariance(sensing_cov); !s) return Error{"sensing: " + s.message()};
  auto slot = [&](FrameId f) {
    return B * static_cast<int>(std::find(S.begin(), S.end(), f) - S.begin());
  };
  const MatrixXd& Sigma = joint.value();
  const int n = B * static_cast<int>(S.size());
  // The sensing of D = Xi⁻¹ Xj, linearised: δD = Ji δi + Jj δj, noise sensing_cov.
  typename Pose::Jacobian Ji, Jj;
  (void)between(pose(i), pose(j), &Ji, &Jj);
  const int rows = linear() ? kT : B;  // without angular error only the translation is news
  MatrixXd H = MatrixXd::Zero(rows, n);
  H.middleCols(slot(i), B) = Ji.topRows(rows);
  H.middleCols(slot(j), B) = Jj.topRows(rows);
  const MatrixXd R = sensing_cov.topLeftCorner(rows, rows);
  const MatrixXd SHt = Sigma * H.transpose();
  const MatrixXd innov = H * SHt + R;
  const Eigen::LDLT<MatrixXd> ldlt(innov);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0.0).all()) {
    return Error{
        "the proposed sensing's innovation covariance is singular (an exact sensing of "
        "an exactly known relation)"};
  }
  const MatrixXd after = Sigma - SHt * ldlt.solve(SHt.transpose());
  // relative(a, b) before and after, from the same joint marginal.
  auto relative_of = [&](const MatrixXd& J) {
    return detail::relative_from_joint(pose(a), pose(b), J.block<B, B>(slot(a), slot(a)),
                                       J.block<B, B>(slot(a), slot(b)),
                                       J.block<B, B>(slot(b), slot(b)));
  };
  Plan<Pose> out;
  out.before = relative_of(Sigma);
  out.after = relative_of(after);
  if (region) {
    const Eigen::Vector2d c = out.before.mean.translation().template head<2>();
    auto p0 = probability_in_polygon(c, out.before.cov.template topLeftCorner<2, 2>(), *region);
    auto p1 = probability_in_polygon(c, out.after.cov.template topLeftCorner<2, 2>(), *region);
    if (!p0 || !p1) return Error{"region: " + (p0 ? p1.error().message : p0.error().message)};
    out.probability_before = p0.value();
    out.probability_after = p1.value();
  }
  return out;
}

#define AT_INSTANTIATE(Pose)                                                                     \
  template Expected<FeasibilityReport<Pose>> RecursiveEstimator<Pose>::feasibility(              \
      FrameId, FrameId, const FieldOfView&, double) const;                                       \
  template Expected<SensingReport<Pose>> RecursiveEstimator<Pose>::sense(                        \
      FrameId, FrameId, std::span<const ApproxTransform<Pose>>, double);                         \
  template Expected<SensingReport<Pose>> RecursiveEstimator<Pose>::sense_polar(                  \
      FrameId, FrameId, std::span<const PolarSensing>, double);                                  \
  template Expected<Plan<Pose>> RecursiveEstimator<Pose>::plan(                                  \
      FrameId, FrameId, const Covariance&, FrameId, FrameId, const std::optional<Polygon>&) const;
AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
