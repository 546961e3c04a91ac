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

namespace detail {

template <class Pose>
Status check_connected(const Network<Pose>& net, const std::vector<FrameId>& ref) {
  const auto c = net.components();
  std::vector<char> anchored(c.count, 0);
  for (FrameId f : ref) anchored[c.of_frame[f]] = 1;
  std::vector<std::string> lost;
  int count = 0;
  for (FrameId f = 0; f < net.frame_count(); ++f) {
    if (anchored[c.of_frame[f]]) continue;
    if (++count <= 10) lost.push_back(net.frame(f).name);
  }
  if (count == 0) return {};
  return Error{detail::not_connected_message(count, "frame(s) are", net.frame(ref.front()).name,
                                             lost)};
}

}  // namespace detail

namespace {

using detail::check_connected;

// Prim's algorithm outward from the reference frames over the most certain ATs (smallest
// covariance trace first); poses by compounding. Frames already placed keep their pose.
template <class Pose>
void grow_tree(const Network<Pose>& net, const std::vector<FrameId>& ref,
               std::vector<std::optional<Pose>>& pose) {
  const auto inc = net.incidence();
  using Item = std::pair<double, std::pair<AtId, FrameId>>;  // (cost, (AT, frame it reaches))
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  std::vector<char> done(net.frame_count(), 0);
  auto cost = [&](AtId e) { return net.at(e).at.cov.trace(); };
  auto visit = [&](FrameId f) {
    done[f] = 1;
    for (AtId e : inc[f]) {
      const FrameId o = net.at(e).from == f ? net.at(e).to : net.at(e).from;
      if (!done[o]) queue.push({cost(e), {e, o}});
    }
  };
  for (FrameId f : ref) {
    if (!pose[f]) pose[f] = Pose();
    visit(f);
  }
  while (!queue.empty()) {
    const auto [c, item] = queue.top();
    queue.pop();
    const auto [e, f] = item;
    if (done[f]) continue;
    const auto& a = net.at(e);
    const bool forward = a.to == f;
    const FrameId from = forward ? a.from : a.to;
    if (!pose[f])
      pose[f] =
          forward ? compose(*pose[from], a.at.mean) : compose(*pose[from], inverse(a.at.mean));
    visit(f);
  }
}

// ---- the linear solves of the chordal relaxation and the no-angular-error case --------------

}  // namespace

namespace detail {

template <class Pose>
Status chordal_rotations(const Network<Pose>& net, const Index& ix, const Weights<Pose>& w,
                         std::vector<Pose>& poses, const detail::PatternPtr& pattern) {
  if constexpr (Pose::kDof == 3) {
    using M = Eigen::Matrix2d;
    LinearSystem<2> sys(ix.free, pattern);
    for (AtId k = 0; k < net.at_count(); ++k) {
      const auto& e = net.at(k);
      const M Mz = e.at.mean.rotation();  // v_j = M_z v_i for v = (cos, sin)
      const double wt =
          w.regular[k] ? w.information[k](2, 2) : 1.0 / std::max(e.at.cov(2, 2), 1e-12);
      const int i = ix.block[e.from], j = ix.block[e.to];
      Eigen::Vector2d r = Eigen::Vector2d::Zero();
      const Eigen::Vector2d vi(poses[e.from].cos_theta(), poses[e.from].sin_theta());
      const Eigen::Vector2d vj(poses[e.to].cos_theta(), poses[e.to].sin_theta());
      if (i < 0) r += Mz * vi;
      if (j < 0) r -= vj;
      sys.add(i, j, -Mz, M::Identity(), r, wt * M::Identity());
    }
    auto x = sys.solve();
    if (!x) return Error{"chordal rotations: " + x.error().message};
    for (FrameId f = 0; f < net.frame_count(); ++f) {
      const int b = ix.block[f];
      if (b < 0) continue;
      const Eigen::Vector2d v = x.value().col(0).segment<2>(2 * b);
      poses[f] = Pose2(poses[f].x, poses[f].y, std::atan2(v.y(), v.x()));
    }
  } else {
    // R_j = R_i R_z row by row: each row u = R(r, :)ᵀ obeys u_j = R_zᵀ u_i, so the three rows are
    // three right-hand sides of one system of 3 unknowns per frame (the weights are isotropic).
    using M = Eigen::Matrix3d;
    LinearSystem<3, 3> sys(ix.free, pattern);
    for (AtId k = 0; k < net.at_count(); ++k) {
      const auto& e = net.at(k);
      const M RzT = e.at.mean.rotation().transpose();
      double wt;
      if (w.regular[k]) {
        wt = w.information[k].template bottomRightCorner<3, 3>().trace() / 12.0;  // q_vec ≈ φ/2
      } else {
        wt = 3.0 / std::max(e.at.cov.template bottomRightCorner<3, 3>().trace(), 1e-12);
      }
      const int i = ix.block[e.from], j = ix.block[e.to];
      // Column r of the right-hand side is row r of the fixed frames' rotations, moved across.
      M r = M::Zero();
      if (i < 0) r += RzT * poses[e.from].rotation().transpose();
      if (j < 0) r -= poses[e.to].rotation().transpose();
      sys.add(i, j, -RzT, M::Identity(), r, wt * M::Identity());
    }
    auto x = sys.solve();
    if (!x) return Error{"chordal rotations: " + x.error().message};
    for (FrameId f = 0; f < net.frame_count(); ++f) {
      const int b = ix.block[f];
      if (b < 0) continue;
      const M R = x.value().middleRows<3>(3 * b).transpose();  // column r back to row r
      Eigen::JacobiSVD<M> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
      M D = M::Identity();
      D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
      const M P = svd.matrixU() * D * svd.matrixV().transpose();
      poses[f] = Pose3(poses[f].t, Eigen::Quaterniond(P));
    }
  }
  return {};
}

template Status check_connected(const Network<Pose2>&, const std::vector<FrameId>&);
template Status check_connected(const Network<Pose3>&, const std::vector<FrameId>&);
template Status chordal_rotations(const Network<Pose2>&, const Index&, const Weights<Pose2>&,
                                  std::vector<Pose2>&, const PatternPtr&);
template Status chordal_rotations(const Network<Pose3>&, const Index&, const Weights<Pose3>&,
                                  std::vector<Pose3>&, const PatternPtr&);

}  // namespace detail

using detail::chordal_rotations;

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

namespace {

// initial_values on the free frames' index `ix` (of `ref`) and its analysed block pattern (the
// estimator shares both with its normal equations).
template <class Pose>
Expected<std::vector<Pose>> start_values(const Network<Pose>& net,
                                         const std::vector<FrameId>& ref, Initialisation how,
                                         Initialisation* used, const Weights<Pose>& w,
                                         const Index& ix, const detail::PatternPtr& pattern) {
  const bool file_poses = std::any_of(net.frames().begin(), net.frames().end(),
                                      [](const auto& f) { return f.initial.has_value(); });
  auto start = [&](Initialisation which) -> Expected<std::vector<Pose>> {
    std::vector<std::optional<Pose>> pose(net.frame_count());
    for (FrameId f : ref) pose[f] = net.frame(f).initial.value_or(Pose());
    if (which == Initialisation::kFile) {
      for (FrameId f = 0; f < net.frame_count(); ++f)
        if (net.frame(f).initial) pose[f] = net.frame(f).initial;
    }
    // The chordal relaxation reads only the reference frames' poses and sets every other one
    // whole; the file's start needs the tree only for frames the file gives no pose.
    const bool placed = std::all_of(pose.begin(), pose.end(), [](const auto& p) { return p; });
    if (which != Initialisation::kChordal && !placed) grow_tree(net, ref, pose);
    std::vector<Pose> out(net.frame_count());
    for (FrameId f = 0; f < net.frame_count(); ++f) out[f] = pose[f].value_or(Pose());
    if (which == Initialisation::kChordal) {
      if (Status s = chordal_rotations(net, ix, w, out, pattern); !s) return Error{s.message()};
      if (Status s = solve_translations(net, ix, translation_information(net, w), out, pattern);
          !s) {
        return Error{s.message()};
      }
    }
    return out;
  };
  if (how != Initialisation::kAuto) {
    if (used) *used = how;
    return start(how);
  }
  auto chordal = start(Initialisation::kChordal);
  if (used) *used = Initialisation::kChordal;
  if (!file_poses) return chordal;
  auto file = start(Initialisation::kFile);
  if (!file) return file;
  if (chordal && !(chi2(net, file.value()) < chi2(net, chordal.value()))) return chordal;
  if (used) *used = Initialisation::kFile;
  return file;
}

}  // namespace

template <class Pose>
Expected<std::vector<Pose>> initial_values(const Network<Pose>& net,
                                           const std::vector<FrameId>& ref, Initialisation how,
                                           Initialisation* used) {
  for (FrameId f : ref) {
    if (f < 0 || f >= net.frame_count()) return Error{"reference frame id out of range"};
  }
  auto w = weights_of(net);
  if (!w) return w.error();
  const Index ix = index_frames(net.frame_count(), ref);
  return start_values(net, ref, how, used, w.value(), ix,
                      BlockPattern::analyse(ix.free, block_pairs(net, ix)));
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
  template Expected<std::vector<Pose>> initial_values(                    \
      const Network<Pose>&, const std::vector<FrameId>&, Initialisation,  \
      Initialisation*);                                                   \
  template Expected<Estimate<Pose>> estimate(const Network<Pose>&, const EstimateOptions&);

AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
