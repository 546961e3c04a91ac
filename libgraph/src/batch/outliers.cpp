// The robust solve: graduated non-convexity with the truncated least-squares cost on the chordal
// relaxation's two linear stages and the nonlinear problem, then the nonlinear problem on the ATs
// kept, re-judged until they settle (outliers.hpp).
#include "atnet/graph/batch/outliers.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <optional>

#include "atnet/gaussian.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "batch/problem.hpp"

namespace atnet::graph {
namespace {

using detail::Index;
using detail::PatternPtr;
using detail::Weights;

// The weight GNC gives a residual r² at the surrogate's μ for the threshold c² (Yang et al.,
// the truncated least-squares case): 1 inside μ/(μ+1)·c², 0 past (μ+1)/μ·c², in between
// c·√(μ(μ+1))/r − μ. As μ grows the band narrows to c² and the weights become 0 or 1.
double tls_weight(double r2, double c2, double mu) {
  if (r2 <= mu / (mu + 1.0) * c2) return 1.0;
  if (r2 >= (mu + 1.0) / mu * c2) return 0.0;
  return std::sqrt(c2 * mu * (mu + 1.0) / r2) - mu;
}

// A weight that is neither (near) 0 nor 1: the surrogate has not reached the truncated cost.
bool undecided(double w) { return w > 1e-6 && w < 1.0 - 1e-6; }

// Graduated non-convexity over the ATs marked `candidate` (the others keep their weight: 1 for a
// known inlier, 0 for one an earlier stage rejected). `solve(weight)` solves the weighted problem
// and gives every AT's r². On return the candidates' weights are 1 where r² ≤ c² at the last
// solve and 0 elsewhere; the count of solves is returned.
template <class Solve>
Expected<int> graduated(std::vector<double>& weight, const std::vector<char>& candidate, double c2,
                        const OutlierOptions& o, double mu_factor, Solve&& solve) {
  auto r2 = solve(weight);
  if (!r2) return r2.error();
  int steps = 1;
  double worst = 0.0;
  for (std::size_t k = 0; k < weight.size(); ++k)
    if (candidate[k]) worst = std::max(worst, r2.value()[k]);
  if (worst > c2) {
    // μ₀ makes the surrogate convex over every residual seen (Yang et al., Remark 5).
    double mu = c2 / (2.0 * worst - c2);
    for (int s = 0; s < o.max_steps; ++s) {
      bool open = false;
      for (std::size_t k = 0; k < weight.size(); ++k) {
        if (!candidate[k]) continue;
        weight[k] = tls_weight(r2.value()[k], c2, mu);
        open = open || undecided(weight[k]);
      }
      r2 = solve(weight);
      if (!r2) return r2.error();
      ++steps;
      if (!open) break;
      mu *= mu_factor;
    }
  }
  for (std::size_t k = 0; k < weight.size(); ++k)
    if (candidate[k]) weight[k] = r2.value()[k] <= c2 ? 1.0 : 0.0;
  return steps;
}

// The information over the two parts of an AT's error: the rotation's marginal (the translation
// left free, as in the rotation stage) and the translation's given the rotation.
template <class Pose>
struct PartInformation {
  static constexpr int kT = Pose::kDof == 3 ? 2 : 3, kR = Pose::kDof - kT;
  std::vector<Eigen::Matrix<double, kR, kR>> rotation;
  std::vector<Eigen::Matrix<double, kT, kT>> translation;
};

template <class Pose>
PartInformation<Pose> part_information(const Weights<Pose>& w) {
  using P = PartInformation<Pose>;
  constexpr int kT = P::kT, kR = P::kR;
  P out;
  out.rotation.resize(w.information.size());
  out.translation.resize(w.information.size());
  for (std::size_t k = 0; k < w.information.size(); ++k) {
    const auto& W = w.information[k];
    const typename Pose::Covariance S = W.inverse();
    out.rotation[k] = Eigen::Matrix<double, kR, kR>(S.template bottomRightCorner<kR, kR>()).inverse();
    out.translation[k] = W.template topLeftCorner<kT, kT>();
  }
  return out;
}

// Each AT's χ² of one part of its error at the poses, with that part's information.
enum class Part { kRotation, kTranslation };
template <class Pose>
std::vector<double> part_chi2(const Network<Pose>& net, const PartInformation<Pose>& parts,
                              const std::vector<Pose>& poses, Part part) {
  constexpr int kT = PartInformation<Pose>::kT, kR = PartInformation<Pose>::kR;
  std::vector<double> r2(net.at_count());
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const auto err = measurement_error(e.at.mean, poses[e.from], poses[e.to]);
    if (part == Part::kRotation) {
      const Eigen::Matrix<double, kR, 1> er = err.template tail<kR>();
      r2[k] = er.dot(parts.rotation[k] * er);
    } else {
      const Eigen::Matrix<double, kT, 1> et = err.template head<kT>();
      r2[k] = et.dot(parts.translation[k] * et);
    }
  }
  return r2;
}

// Each AT's χ² at the poses (g2o's error, the file's information).
template <class Pose>
std::vector<double> at_chi2(const Network<Pose>& net, const Weights<Pose>& w,
                            const std::vector<Pose>& poses) {
  std::vector<double> r2(net.at_count());
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const auto err = measurement_error(e.at.mean, poses[e.from], poses[e.to]);
    r2[k] = err.dot(w.information[k] * err);
  }
  return r2;
}

// The ATs a stage's solves use. Where the trusted ATs hold every frame to the reference, an AT
// whose weight is negligible leaves the system: a false closure between distant frames would
// otherwise fill the factor (with half the closures false, the factorisations took 90% of the
// time). Elsewhere every AT stays, at a floored weight.
template <class Pose>
struct Active {
  Network<Pose> net;
  std::vector<AtId> of;  // net.at(i) is the full network's AT of[i]
  std::vector<char> in;  // per AT of the full network: in `net`
  Weights<Pose> w;       // the full weights of those ATs, scaled by their GNC weights
  PatternPtr pattern;
  bool droppable = false;
  int version = 0;  // counts rebuilds
};

// A GNC weight below this counts as 0 for the systems' pattern (its pull is below a thousandth of
// a kept AT's of the same information).
constexpr double kNegligible = 1e-3;

template <class Pose>
void rebuild(Active<Pose>& a, const Network<Pose>& net, const Weights<Pose>& w,
             const std::vector<double>& weight, const Index& ix) {
  std::vector<char> keep(net.at_count(), 1);
  if (a.droppable)
    for (AtId k = 0; k < net.at_count(); ++k) keep[k] = weight[k] > kNegligible;
  a.net = subnetwork(net, keep);
  a.in = keep;
  a.of.clear();
  a.w.information.clear();
  a.w.regular.clear();
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (!keep[k]) continue;
    a.of.push_back(k);
    a.w.information.push_back(w.information[k]);
    a.w.regular.push_back(1);
  }
  a.w.rotations_exact = false;
  a.pattern = BlockPattern::analyse(ix.free, detail::block_pairs(a.net, ix));
  ++a.version;
}

// Rebuilds when 1% of the active ATs have a negligible weight or an AT left out has regained
// weight; then scales the weights.
template <class Pose>
void update(Active<Pose>& a, const Network<Pose>& net, const Weights<Pose>& w,
            const std::vector<double>& weight, const Index& ix) {
  if (a.droppable) {
    std::size_t zero = 0;
    bool back = false;
    for (AtId k = 0; k < net.at_count(); ++k) {
      if (a.in[k])
        zero += weight[k] <= kNegligible;
      else
        back = back || weight[k] > 10 * kNegligible;  // (hysteresis: no rebuild per flicker)
    }
    if (back || (zero > 0 && 100 * zero >= a.of.size())) rebuild(a, net, w, weight, ix);
  }
  for (std::size_t i = 0; i < a.of.size(); ++i) {
    const double wt = weight[a.of[i]];
    a.w.information[i] = (a.droppable && wt <= kNegligible ? 0.0 : std::max(wt, 1e-6)) *
                         w.information[a.of[i]];
  }
}


// Each AT's leave-one-out χ² at an optimum of the ATs kept: how much their χ² falls, to first
// order, when that AT alone is taken out. With e its error, Σ its covariance, J its error's
// Jacobian in the two frames and P their joint covariance, Σ − J P Jᵀ is the error's covariance
// and the fall is eᵀ (Σ − J P Jᵀ)⁻¹ e: the χ² of the AT against the prediction of all the others
// (the paper's gate, Section 6.2). Taking the AT out lowers the truncated cost iff this exceeds
// c². Marked 0 where the others do not predict it (its frames held by it alone).
template <class Pose>
Expected<std::vector<double>> leave_one_out_chi2(const Network<Pose>& net, const Weights<Pose>& w,
                                                 const std::vector<char>& keep,
                                                 const std::vector<char>& judged,
                                                 const Estimate<Pose>& at,
                                                 const EstimateOptions& options) {
  using Cov = typename Pose::Covariance;
  auto m = Marginals<Pose>::compute(subnetwork(net, keep), at, options);
  if (!m) return m.error();
  (void)m->all_covariances();  // the recursion: every pair an AT couples is on its pattern
  std::vector<double> out(net.at_count(), 0.0);
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (!keep[k] || !judged[k]) continue;
    const auto& e = net.at(k);
    typename Pose::Jacobian Ja, Jb;
    const auto err = measurement_error(e.at.mean, at.poses[e.from], at.poses[e.to], &Ja, &Jb);
    const typename Pose::Jacobian Pab = m->cross_covariance(e.from, e.to);
    const Cov Jab = Ja * Pab * Jb.transpose();
    const Cov predicted = Ja * m->covariance(e.from) * Ja.transpose() + Jab + Jab.transpose() +
                          Jb * m->covariance(e.to) * Jb.transpose();
    const Cov sigma = w.information[k].inverse();
    const Cov S = sigma - predicted;
    // S whitened by Σ = L Lᵀ (L⁻¹ S L⁻ᵀ, between 0 and 1 in every direction): an eigenvalue
    // this small is a direction the others leave to the AT alone (it holds a frame by itself).
    const Eigen::LLT<Cov> ls(sigma);
    Cov white = ls.matrixL().solve(S);
    white = ls.matrixL().solve(Cov(white.transpose())).transpose();
    const Eigen::SelfAdjointEigenSolver<Cov> es(0.5 * (white + white.transpose()));
    if (ls.info() != Eigen::Success || !(es.eigenvalues().minCoeff() > 1e-9)) continue;
    out[k] = err.dot(S.ldlt().solve(err));
  }
  return out;
}

// A frame held only by rejected ATs would be cut off from the reference frames: the rejected ATs
// that join a part the kept ones leave apart come back, the best-fitting (lowest r²) first. (At
// the optimum such an AT fits exactly: nothing else pulls on the frames it alone holds.) The
// reference frames count as joined: two parts each held by a reference frame stay apart.
template <class Pose>
void keep_connected(const Network<Pose>& net, const std::vector<FrameId>& ref,
                    std::vector<char>& keep, const std::vector<double>& r2) {
  std::vector<int> parent(net.frame_count());
  for (int f = 0; f < net.frame_count(); ++f) parent[f] = f;
  auto root = [&](int f) {
    while (parent[f] != f) f = parent[f] = parent[parent[f]];
    return f;
  };
  for (FrameId f : ref) parent[root(f)] = root(ref.front());
  for (AtId k = 0; k < net.at_count(); ++k)
    if (keep[k]) parent[root(net.at(k).from)] = root(net.at(k).to);
  std::vector<AtId> out;
  for (AtId k = 0; k < net.at_count(); ++k)
    if (!keep[k]) out.push_back(k);
  std::sort(out.begin(), out.end(), [&](AtId a, AtId b) { return r2[a] < r2[b]; });
  for (AtId k : out) {
    const int a = root(net.at(k).from), b = root(net.at(k).to);
    if (a == b) continue;
    parent[a] = b;
    keep[k] = 1;
  }
}

}  // namespace

template <class Pose>
bool is_odometry(const Network<Pose>& net, AtId at) {
  const auto& e = net.at(at);
  return std::abs(e.from - e.to) == 1;
}

template <class Pose>
Network<Pose> subnetwork(const Network<Pose>& net, const std::vector<char>& keep,
                         const std::vector<Pose>* poses) {
  Network<Pose> out;
  const int n = static_cast<int>(std::count(keep.begin(), keep.end(), 1));
  out.reserve(net.frame_count(), n);
  for (FrameId f = 0; f < net.frame_count(); ++f) {
    const auto& fr = net.frame(f);
    (void)out.add_frame(fr.name, poses ? std::optional<Pose>((*poses)[f]) : fr.initial);
    out.frames()[f].fixed = fr.fixed;
    out.frames()[f].field_of_view = fr.field_of_view;
  }
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (!keep[k]) continue;
    const auto& e = net.at(k);
    (void)out.add_at(e.name, e.from, e.to, e.at, e.file_noise, e.line);
    out.ats().back().kind = e.kind;
    out.ats().back().tag = e.tag;
  }
  // The range-bearing sensings keep their place among the ATs kept.
  std::vector<int> kept_before(net.at_count() + 1, 0);
  for (AtId k = 0; k < net.at_count(); ++k) kept_before[k + 1] = kept_before[k] + (keep[k] != 0);
  out.polar_sensings() = net.polar_sensings();
  for (auto& p : out.polar_sensings())
    p.after_ats = kept_before[std::clamp(p.after_ats, 0, net.at_count())];
  return out;
}

namespace {

// The robust solve with every threshold scaled by `scale` (the noise's scale, 1 for the file's).
template <class Pose>
Expected<RobustEstimate<Pose>> robust_solve(const Network<Pose>& net,
                                            const EstimateOptions& options,
                                            const OutlierOptions& o, double scale) {
  constexpr int B = Pose::kDof, kT = B == 3 ? 2 : 3, kR = B - kT;
  if (!(o.probability > 0.0 && o.probability < 1.0))
    return Error{"the outlier threshold's probability must be in (0, 1)"};
  if (!(o.gate_probability > 0.0 && o.gate_probability < 1.0))
    return Error{"the leave-one-out gate's probability must be in (0, 1)"};
  if (!(o.mu_factor > 1.0)) return Error{"GNC's growth of mu must be above 1"};
  if (o.max_steps < 1 || o.max_rounds < 1 || o.round_iterations < 1)
    return Error{"the outlier search needs at least one GNC step, one round and one iteration a round"};
  if (net.frame_count() == 0) return Error{"the network is empty"};
  if (net.at_count() == 0) return Error{"the network has no ATs"};
  const std::vector<FrameId> ref =
      options.reference.empty() ? default_reference(net) : options.reference;
  for (FrameId f : ref)
    if (f < 0 || f >= net.frame_count()) return Error{"reference frame id out of range"};
  if (Status s = detail::check_connected(net, ref); !s) return Error{s.message()};
  auto w = detail::weights_of(net);
  if (!w) return w.error();
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (!w->regular[k]) {
      const auto& e = net.at(k);
      return Error{"AT '" + e.name + "' (" + net.frame(e.from).name + " -> " +
                   net.frame(e.to).name +
                   ") has no angular error or a singular covariance: an AT's χ² can be judged only "
                   "with a full information matrix, so outliers cannot be sought in this network"};
    }
  }

  RobustEstimate<Pose> out;
  out.noise_scale = scale;
  out.threshold = scale * chi2_quantile(o.probability, B);
  const int n = net.at_count();
  std::vector<char> trusted(n, 0), candidate(n, 0);
  for (AtId k = 0; k < n; ++k) {
    trusted[k] = o.trust_odometry && is_odometry(net, k);
    candidate[k] = !trusted[k];
    out.trusted += trusted[k];
  }
  // The ATs kept, solved and re-judged at each optimum until the set of kept ATs stops changing.
  // Each round is the ordinary solve of the ATs kept (the caller's start, with the last round's
  // poses as the file's: with auto, whichever of them and the chordal start of the kept ATs has
  // the lower χ²), so the last round is the answer.
  EstimateOptions inner = options;
  inner.loss = RobustLoss::kNone;
  inner.reference = ref;
  struct State {
    std::vector<char> keep;
    Estimate<Pose> estimate;
    std::vector<double> r2;
    double cost = 0.0;  // the truncated cost Σ min(χ², c²) (odometry untruncated) at the optimum
    bool settled = false;
  };
  auto truncated_cost = [&](const std::vector<double>& r2) {
    double c = 0.0;
    for (AtId k = 0; k < n; ++k) c += trusted[k] ? r2[k] : std::min(r2[k], out.threshold);
    return c;
  };
  // `given`: the poses to start from (none: the network's own initial poses).
  auto settle = [&](std::vector<char> keep,
                    std::optional<std::vector<Pose>> given) -> Expected<State> {
    State st;
    std::vector<Pose> start;
    bool finish = false;  // the set settled on a round cut short: solved to the end
    for (int round = 1; round <= o.max_rounds; ++round) {
      // (after the first round the start is an optimum: no chordal start to compare with)
      EstimateOptions each = inner;
      if (round > 1) each.initialisation = Initialisation::kFile;
      if (!finish) each.max_iterations = std::min(inner.max_iterations, o.round_iterations);
      const std::vector<Pose>* from = round > 1 ? &start : given ? &*given : nullptr;
      const auto kept = subnetwork(net, keep, from);
      auto e = estimate(kept, each);
      if (!e && each.algorithm == Algorithm::kGaussNewton) {
        // Gauss-Newton can meet singular normal equations far from the optimum (parking-garage
        // with false closures kept, at its third iteration): Levenberg-Marquardt's damping can't.
        each.algorithm = Algorithm::kLevenbergMarquardt;
        e = estimate(kept, each);
      }
      if (!e) return Error{"outliers, solving the ATs kept: " + e.error().message};
      ++out.rounds;
      const bool cut_short = e->reason == StopReason::kIterationLimit &&
                             each.max_iterations < inner.max_iterations;
      start = e.value().poses;
      st.estimate = std::move(e).value();
      st.r2 = at_chi2(net, w.value(), start);
      std::vector<char> next(n, 0);
      for (AtId k = 0; k < n; ++k) next[k] = trusted[k] || st.r2[k] <= out.threshold;
      keep_connected(net, ref, next, st.r2);
      finish = next == keep && cut_short;
      if (next == keep && !cut_short) {
        st.settled = true;
        break;
      }
      keep = std::move(next);
      if (round == o.max_rounds) {  // the last kept set, solved
        auto last = estimate(subnetwork(net, keep, &start), inner);
        if (!last) return Error{"outliers, solving the ATs kept: " + last.error().message};
        st.estimate = std::move(last).value();
        st.r2 = at_chi2(net, w.value(), st.estimate.poses);
      }
    }
    st.keep = std::move(keep);
    st.cost = truncated_cost(st.r2);
    return st;
  };
  // A stage's verdicts (weights 0/1), settled from its poses.
  auto settle_verdicts = [&](const std::vector<double>& wt, const std::vector<Pose>& at) {
    std::vector<char> keep(n, 0);
    for (AtId k = 0; k < n; ++k) keep[k] = trusted[k] || wt[k] > 0.5;
    keep_connected(net, ref, keep, at_chi2(net, w.value(), at));
    return settle(std::move(keep), at);
  };
  Expected<State> best = Error{"no stage ran"};
  std::vector<double> weight(n, 1.0);
  const Index ix = detail::index_frames(net.frame_count(), ref);
  std::vector<Pose> poses(net.frame_count());
  for (FrameId f : ref) poses[f] = net.frame(f).initial.value_or(Pose());
  if (ix.free > 0 && out.trusted < n) {
    const auto parts = part_information(w.value());
    Active<Pose> active;
    {
      std::vector<char> held(n, 0);
      for (AtId k = 0; k < n; ++k) held[k] = trusted[k];
      active.droppable = detail::check_connected(subnetwork(net, held), ref).ok();
    }
    rebuild(active, net, w.value(), weight, ix);
    // Stage 1: the rotations, each step one linear solve of the chordal relaxation.
    auto rotations = [&](const std::vector<double>& wt) -> Expected<std::vector<double>> {
      update(active, net, w.value(), wt, ix);
      if (Status s = detail::chordal_rotations(active.net, ix, active.w, poses, active.pattern); !s)
        return Error{s.message()};
      return part_chi2(net, parts, poses, Part::kRotation);
    };
    auto s1 = graduated(weight, candidate, scale * chi2_quantile(o.probability, kR), o, o.mu_factor, rotations);
    if (!s1) return Error{"outliers, rotation stage: " + s1.error().message};
    // Stage 2: the translations given those rotations (linear), GNC over the ATs stage 1 kept.
    std::vector<char> left(n, 0);
    for (AtId k = 0; k < n; ++k) left[k] = candidate[k] && weight[k] > 0.5;
    auto translations = [&](const std::vector<double>& wt) -> Expected<std::vector<double>> {
      update(active, net, w.value(), wt, ix);
      if (Status s = detail::solve_translations(
              active.net, ix, detail::translation_information(active.net, active.w), poses,
              active.pattern);
          !s) {
        return Error{s.message()};
      }
      return part_chi2(net, parts, poses, Part::kTranslation);
    };
    auto st = graduated(weight, left, scale * chi2_quantile(o.probability, kT), o, o.mu_factor, translations);
    if (!st) return Error{"outliers, translation stage: " + st.error().message};
    // The linear stages' verdicts are one candidate answer; the nonlinear stage's another (each
    // wins on some logs: measured on M3500, intel and FR079 with random, local and grouped false
    // closures); the lower truncated cost is taken (below).
    const std::vector<double> linear_weight = weight;
    const std::vector<Pose> linear_poses = poses;
    // Stage 3: the full problem, GNC over the ATs stage 1 kept (stage 2's verdicts the first
    // weights), one Gauss-Newton step per μ from the previous step's poses.
    std::optional<detail::NormalEquations<Pose>> ne;
    int ne_version = -1;
    auto full = [&](const std::vector<double>& wt) -> Expected<std::vector<double>> {
      update(active, net, w.value(), wt, ix);
      if (ne_version != active.version) {
        ne.emplace(active.net, ix, active.w, active.pattern);
        ne->chol.set_threads(detail::factor_threads(options.threads));
        ne_version = active.version;
      }
      // A step whose normal equations are not positive definite (far from the optimum, in 3-D)
      // is damped, as Levenberg-Marquardt would, until they are.
      Status factored = Error{""};
      for (double damping : {0.0, 1e-8, 1e-6, 1e-4, 1e-2, 1.0}) {
        ne->linearise(poses, RobustLoss::kNone, 1.0);
        if (damping > 0)
          for (int k = 0; k < B * ix.free; ++k)
            ne->chol.add_diagonal(k, damping * std::max(ne->chol.diagonal(k), 1e-12));
        if ((factored = ne->chol.factorize())) break;
      }
      if (!factored) return Error{factored.message()};
      const Eigen::VectorXd delta = ne->chol.solve(-ne->g);
      if (!delta.allFinite()) return Error{"the Gauss-Newton step is not finite"};
      for (FrameId f = 0; f < net.frame_count(); ++f) {
        const int b = ix.block[f];
        if (b >= 0) poses[f] = plus(poses[f], typename Pose::Tangent(delta.template segment<B>(B * b)));
      }
      return at_chi2(net, w.value(), poses);
    };
    auto s2 = graduated(weight, left, out.threshold, o, o.mu_factor, full);
    out.gnc_steps = s1.value() + st.value() + (s2 ? s2.value() : 0);
    bool same_verdicts = static_cast<bool>(s2);
    if (s2) {
      best = settle_verdicts(weight, poses);
      if (!best) return best.error();
      for (AtId k = 0; k < n && same_verdicts; ++k)
        same_verdicts = (weight[k] > 0.5) == (linear_weight[k] > 0.5);
    } else {
      out.note = "the nonlinear stage failed (" + s2.error().message +
                 "): the answer is the linear stages' verdicts, settled";
    }
    // (verdicts equal to the nonlinear stage's are not settled again: from the same set they
    // would settle the same way but for their start; only a different set is a second candidate)
    if (!same_verdicts) {
      auto other = settle_verdicts(linear_weight, linear_poses);
      if (!other) return other.error();
      if (!best || other->cost < best->cost) best = std::move(other);
    }
  } else {
    // Nothing to judge: the ordinary solve, from the caller's start and the file's poses.
    best = settle(std::vector<char>(n, 1), std::nullopt);
    if (!best) return best.error();
  }

  // A local move: the trial set settled from the best answer's poses, taken where its truncated
  // cost is lower. True when taken.
  auto improves = [&](std::vector<char> trial) -> Expected<bool> {
    auto s = settle(std::move(trial), best->estimate.poses);
    if (!s) return s.error();
    if (!(s->cost < best->cost * (1 - 1e-9))) return false;
    best = std::move(s);
    return true;
  };
  // A local search on the truncated cost: the rejected ATs nearest the threshold come back
  // together (a set of real closures each a little past it at an optimum bent without them), the
  // kept set settles again, and the new optimum is taken where its truncated cost is lower.
  for (double factor : {4.0, 16.0, 64.0}) {
    std::vector<char> trial = best->keep;
    bool any = false;
    for (AtId k = 0; k < n; ++k) {
      if (!trial[k] && best->r2[k] <= factor * out.threshold) trial[k] = 1, any = true;
    }
    if (!any) continue;
    if (auto taken = improves(std::move(trial)); !taken) return taken.error();
  }
  // The other local move: the kept ATs whose leave-one-out χ² is past the gate go (each alone
  // would lower the truncated cost: the gate is past c²), the rest settle again (those of them
  // that fit come back), and the new optimum is taken where its truncated cost is lower. A
  // false closure that the stages kept bends the map until every AT fits within c², so no AT's
  // χ² singles it out; against the prediction of the others it stands out.
  const double gate = scale * chi2_quantile(std::max(o.gate_probability, o.probability), B);
  for (int pass = 0; pass < 3 && out.trusted < n && ix.free > 0; ++pass) {
    auto loo = leave_one_out_chi2(net, w.value(), best->keep, candidate, best->estimate, inner);
    if (!loo) {  // (the answer stands; only this test of it is missing)
      out.note += std::string(out.note.empty() ? "" : "; ") +
                  "the leave-one-out test of the ATs kept could not be made (" +
                  loo.error().message + ")";
      break;
    }
    std::vector<char> trial = best->keep;
    bool any = false;
    for (AtId k = 0; k < n; ++k)
      if (trial[k] && loo.value()[k] > gate) trial[k] = 0, any = true;
    if (!any) break;
    keep_connected(net, ref, trial, best->r2);
    auto taken = improves(std::move(trial));
    if (!taken) return taken.error();
    if (!taken.value()) break;
  }
  const std::vector<char>& keep = best->keep;
  const std::vector<double>& r2 = best->r2;
  out.settled = best->settled;
  out.estimate = std::move(best->estimate);
  out.inliers = subnetwork(net, keep, &out.estimate.poses);
  for (AtId k = 0; k < n; ++k) {
    if (keep[k])
      out.kept.push_back(k);
    else
      out.outliers.push_back({k, r2[k], out.threshold});
  }
  return out;
}

}  // namespace

template <class Pose>
Expected<RobustEstimate<Pose>> estimate_without_outliers(const Network<Pose>& net,
                                                         const EstimateOptions& options,
                                                         const OutlierOptions& o) {
  auto first = robust_solve(net, options, o, 1.0);
  if (!first || !o.scale_from_data) return first;
  // The noise's scale from the data: the median χ² of every loop closure at the first answer
  // (robust while fewer than half of them are false) over the χ² distribution's median; then
  // the whole search again at thresholds of that scale.
  const auto r2 = at_chi2(net, detail::weights_of(net).value(), first->estimate.poses);
  std::vector<double> judged;
  for (AtId k = 0; k < net.at_count(); ++k)
    if (!(o.trust_odometry && is_odometry(net, k))) judged.push_back(r2[k]);
  if (judged.size() < 10) {
    first->note = "the noise's scale needs at least 10 loop closures (there are " +
                  std::to_string(judged.size()) + "): the file's covariances were used";
    return first;
  }
  std::nth_element(judged.begin(), judged.begin() + judged.size() / 2, judged.end());
  const double scale =
      std::clamp(judged[judged.size() / 2] / chi2_quantile(0.5, Pose::kDof), 1e-6, 1e6);
  return robust_solve(net, options, o, scale);
}

#define AT_INSTANTIATE(Pose)                                                                 \
  template bool is_odometry(const Network<Pose>&, AtId);                                    \
  template Network<Pose> subnetwork(const Network<Pose>&, const std::vector<char>&,          \
                                    const std::vector<Pose>*);                               \
  template Expected<RobustEstimate<Pose>> estimate_without_outliers(                         \
      const Network<Pose>&, const EstimateOptions&, const OutlierOptions&);
AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph

