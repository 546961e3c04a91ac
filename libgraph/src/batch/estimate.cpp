#include "atnet/graph/batch/estimate.hpp"

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>

#include "atnet/so3.hpp"
#include "factor/fixed_block_cholesky.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/graph/network/residual.hpp"
#include "batch/problem.hpp"
#include "batch/start.hpp"

namespace atnet::graph {
namespace {

using detail::block_pairs;
using detail::Index;
using detail::index_frames;
using detail::LinearSystem;
using detail::robust_cost;
using detail::solve_translations;
using detail::translation_information;
using detail::Weights;
using detail::weights_of;

// "χ² is not finite: AT 'A' (frames 'a' -> 'b') ..." for the first AT whose term overflows.
template <class Pose>
std::string nonfinite_chi2_culprit(const Network<Pose>& net, const std::vector<Pose>& poses,
                                   const std::vector<typename Pose::Covariance>& information) {
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const auto err = measurement_error(e.at.mean, poses[e.from], poses[e.to]);
    if (!std::isfinite(err.dot(information[k] * err))) {
      return "χ² is not finite: the term of AT '" + e.name + "' ('" + net.frame(e.from).name +
             "' -> '" + net.frame(e.to).name +
             "') overflows (extreme initial poses, mean or information)";
    }
  }
  return "χ² is not finite";
}

}  // namespace

using detail::check_connected;
using detail::grow_tree;
using detail::start_values;


template <class Pose>
std::vector<FrameId> default_reference(const Network<Pose>& net) {
  std::vector<FrameId> f = net.fixed_frames();
  if (f.empty() && net.frame_count() > 0) f.push_back(0);
  return f;
}

template <class Pose>
double chi2(const Network<Pose>& net, const std::vector<Pose>& poses) {
  auto w = weights_of(net);
  if (!w) return std::numeric_limits<double>::quiet_NaN();
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  double s = 0.0;
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const auto err = measurement_error(e.at.mean, poses[e.from], poses[e.to]);
    if (w->regular[k]) {
      s += err.dot(w->information[k] * err);
      continue;
    }
    // A singular covariance: χ² over the components that carry information. weights_of accepts
    // one only without angular error and with a weighable translation (the rotation is exact).
    const auto et = err.template head<kT>();
    s += et.dot(detail::translation_information_of(e, detail::EdgeWeight<Pose>{}) * et);
  }
  return s;
}

template <class Pose>
Expected<Estimate<Pose>> estimate(const Network<Pose>& net, const EstimateOptions& o) {
  constexpr int B = Pose::kDof;
  using Vec = typename Pose::Tangent;
  if (net.frame_count() == 0) return Error{"the network is empty"};
  if (net.at_count() == 0) return Error{"the network has no ATs"};
  Estimate<Pose> est;
  est.reference = o.reference.empty() ? default_reference(net) : o.reference;
  for (FrameId f : est.reference) {
    if (f < 0 || f >= net.frame_count()) return Error{"reference frame id out of range"};
  }
  if (Status s = check_connected(net, est.reference); !s) return Error{s.message()};
  auto w = weights_of(net);
  if (!w) return w.error();
  const Index ix = index_frames(net.frame_count(), est.reference);

  if (w->rotations_exact) {
    // No angular error: rotations exactly from the tree, consistent around every loop; then one
    // linear solve for the translations.
    est.initialisation = Initialisation::kSpanningTree;
    std::vector<std::optional<Pose>> pose(net.frame_count());
    for (FrameId f : est.reference) pose[f] = net.frame(f).initial.value_or(Pose());
    grow_tree(net, est.reference, pose);
    est.poses.resize(net.frame_count());
    for (FrameId f = 0; f < net.frame_count(); ++f) est.poses[f] = pose[f].value_or(Pose());
    for (const auto& e : net.ats()) {
      if (Status s = detail::check_exact_rotation_loop(
              "AT '" + e.name + "' (" + net.frame(e.from).name + " -> " + net.frame(e.to).name + ")",
              est.poses[e.from], est.poses[e.to], e.at.mean);
          !s) {
        return Error{s.message()};
      }
    }
    est.chi2_initial = chi2(net, est.poses);
    if (Status s = solve_translations(net, ix, translation_information(net, w.value()), est.poses);
        !s) {
      return Error{s.message()};
    }
    est.chi2_final = chi2(net, est.poses);
    est.iterations = 1;
    est.reason = StopReason::kLinear;
    est.message = "no angular error: rotations exact, translations by one linear solve";
    return est;
  }

  // One symbolic analysis of the frames' block pattern for the chordal start's two linear
  // systems and the normal equations.
  const auto pattern = BlockPattern::analyse(ix.free, block_pairs(net, ix));
  auto init = start_values(net, est.reference, o.initialisation, &est.initialisation, w.value(),
                           ix, pattern);
  if (!init) return init.error();
  est.poses = std::move(init).value();

  detail::NormalEquations<Pose> ne(net, ix, w.value(), pattern);
  FixedBlockCholesky<B>& chol = ne.chol;
  chol.set_threads(detail::factor_threads(o.threads));
  Eigen::VectorXd& g = ne.g;

  auto cost_at = [&](const std::vector<Pose>& poses, double* plain) {
    double robust = 0.0, s = 0.0;
    for (AtId k = 0; k < net.at_count(); ++k) {
      const auto& e = net.at(k);
      const Vec err = measurement_error(e.at.mean, poses[e.from], poses[e.to]);
      const double sk = err.dot(w->information[k] * err);
      s += sk;
      robust += robust_cost(o.loss, o.loss_scale, sk);
    }
    if (plain) *plain = s;
    return robust;
  };
  auto linearise = [&]() { ne.linearise(est.poses, o.loss, o.loss_scale); };
  auto apply = [&](const std::vector<Pose>& from, const Eigen::VectorXd& delta) {
    std::vector<Pose> to = from;
    for (FrameId f = 0; f < net.frame_count(); ++f) {
      const int b = ix.block[f];
      if (b >= 0) to[f] = plus(from[f], Vec(delta.template segment<B>(B * b)));
    }
    return to;
  };

  double plain = 0.0;
  double cost = cost_at(est.poses, &plain);
  if (!std::isfinite(plain))
    return Error{"the initial " + nonfinite_chi2_culprit(net, est.poses, w->information)};
  est.chi2_initial = plain;
  est.chi2_final = plain;
  if (ix.free == 0) {
    est.reason = StopReason::kConverged;
    est.message = "every frame is a reference frame";
    return est;
  }
  // One iteration's step from the normal equations linearised at est.poses.
  struct Step {
    bool accepted = false;  // false: no damped step decreases the cost (LM)
    Eigen::VectorXd delta;
    std::vector<Pose> poses;
    double cost = 0.0, plain = 0.0;
    double gain_ratio = std::numeric_limits<double>::quiet_NaN();
  };
  // The factored system's solution −H⁻¹g; an Error where it is not finite.
  auto solved = [&](int it) -> Expected<Eigen::VectorXd> {
    Eigen::VectorXd delta = chol.solve(-g);
    if (!delta.allFinite()) {
      return Error{"iteration " + std::to_string(it) +
                   ": the Gauss-Newton step is not finite (the normal equations overflow; "
                   "are the ATs' covariances or the initial poses extreme?)"};
    }
    return delta;
  };
  // Gauss-Newton: the undamped step, taken whatever it does to the cost.
  auto gauss_newton = [&](int it) -> Expected<Step> {
    if (Status f = chol.factorize(); !f) {
      return Error{"iteration " + std::to_string(it) +
                   ": the normal equations are singular at frame '" +
                   detail::frame_of_block(net, ix, chol.failed_block()) +
                   "' (its pose is not determined by the ATs)"};
    }
    auto delta = solved(it);
    if (!delta) return delta.error();
    Step st;
    st.accepted = true;
    st.delta = std::move(delta).value();
    st.poses = apply(est.poses, st.delta);
    st.cost = cost_at(st.poses, &st.plain);
    return st;
  };
  // Levenberg-Marquardt (Nielsen's damping): H + λD, D the diagonal of H, until a step's gain
  // ratio is positive. A rejected step changes only the damping: H + λD from H + λ_applied D
  // (the factorisation keeps H), without assembling the normal equations again. λ and ν carry
  // over from iteration to iteration.
  double lambda = o.initial_damping, nu = 2.0;
  auto levenberg_marquardt = [&](int it) -> Expected<Step> {
    std::vector<double> diag(B * ix.free);
    for (int k = 0; k < B * ix.free; ++k) diag[k] = std::max(chol.diagonal(k), 1e-12);
    double applied = 0.0;  // the damping the normal equations hold now
    Step st;
    for (int attempt = 0; attempt < 20 && !st.accepted; ++attempt) {
      for (int k = 0; k < B * ix.free; ++k) chol.add_diagonal(k, (lambda - applied) * diag[k]);
      applied = lambda;
      if (Status f = chol.factorize(); !f) {
        lambda *= nu;
        nu *= 2.0;
        continue;
      }
      auto delta = solved(it);
      if (!delta) return delta.error();
      st.delta = std::move(delta).value();
      st.poses = apply(est.poses, st.delta);
      st.cost = cost_at(st.poses, &st.plain);
      // Gain ratio against the model's predicted decrease −gᵀδ + λ δᵀDδ (×2 for χ² units).
      double dDd = 0.0;
      for (int k = 0; k < B * ix.free; ++k) dDd += diag[k] * st.delta(k) * st.delta(k);
      const double predicted = -2.0 * g.dot(st.delta) - (-g.dot(st.delta) - lambda * dDd);
      const double rho = predicted > 0 ? (cost - st.cost) / predicted : -1.0;
      if (rho > 0 && std::isfinite(st.cost)) {
        st.accepted = true;
        st.gain_ratio = rho;
        lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
        nu = 2.0;
      } else {
        lambda *= nu;
        nu *= 2.0;
      }
      if (o.on_iteration)
        o.on_iteration({it, st.accepted ? st.plain : plain, lambda, st.delta.cwiseAbs().maxCoeff(),
                        st.accepted, predicted > 0 ? rho : std::numeric_limits<double>::quiet_NaN()});
    }
    return st;
  };
  const bool lm = o.algorithm == Algorithm::kLevenbergMarquardt;
  est.reason = StopReason::kIterationLimit;
  for (int it = 1; it <= o.max_iterations; ++it) {
    linearise();
    auto found = lm ? levenberg_marquardt(it) : gauss_newton(it);
    if (!found) return found.error();
    Step& st = found.value();
    est.iterations = it;
    const double step = st.delta.size() ? st.delta.cwiseAbs().maxCoeff() : 0.0;
    if (!st.accepted) {
      est.reason = StopReason::kConverged;
      est.message = "no step decreases χ² any further (damping " + std::to_string(lambda) + ")";
      break;
    }
    const double old_cost = cost;
    est.poses = std::move(st.poses);
    cost = st.cost;
    plain = st.plain;
    est.chi2_final = plain;
    IterationReport rep{it, plain, lm ? lambda : 0.0, step, true, st.gain_ratio};
    est.history.push_back(rep);
    if (!lm && o.on_iteration) o.on_iteration(rep);
    const double rel = std::abs(old_cost - cost) / std::max(old_cost, 1e-300);
    if (rel < o.relative_chi2_tolerance || step < o.step_tolerance) {
      est.reason = StopReason::kConverged;
      est.message = rel < o.relative_chi2_tolerance ? "relative χ² change below tolerance"
                                                    : "step below tolerance";
      break;
    }
  }
  if (est.reason == StopReason::kIterationLimit) {
    est.message = "stopped after " + std::to_string(o.max_iterations) + " iterations";
  }
  return est;
}

#define AT_INSTANTIATE(Pose)                                              \
  template std::vector<FrameId> default_reference(const Network<Pose>&);  \
  template double chi2(const Network<Pose>&, const std::vector<Pose>&);   \
  template Expected<Estimate<Pose>> estimate(const Network<Pose>&, const EstimateOptions&);

AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
