#include "atnet/graph/uncertainty/calibrate.hpp"

#include <fnmatch.h>

#include <Eigen/Dense>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <optional>
#include <set>

#include "atnet/gaussian.hpp"
#include "atnet/monte_carlo.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/network/residual.hpp"
#include "atnet/graph/uncertainty/trust.hpp"
#include "batch/problem.hpp"

namespace atnet::graph {
namespace {

std::string trim(std::string s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

std::optional<long long> as_integer(const std::string& s) {
  long long v = 0;
  const auto* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, v);
  if (ec != std::errc() || p != end) return std::nullopt;
  return v;
}

// One rule of a group specification, as a predicate on an AT.
template <class Pose>
Expected<std::function<bool(const Network<Pose>&, const Edge<Pose>&)>> rule_of(
    const std::string& rule) {
  using Predicate = std::function<bool(const Network<Pose>&, const Edge<Pose>&)>;
  auto distance = [](const Network<Pose>& n, const Edge<Pose>& e) {
    const auto a = as_integer(n.frame(e.from).name), b = as_integer(n.frame(e.to).name);
    if (a && b) return std::llabs(*a - *b);
    return std::llabs(static_cast<long long>(e.from) - e.to);
  };
  if (rule == "consecutive") {
    return Predicate([](const Network<Pose>&, const Edge<Pose>& e) {
      return std::abs(e.from - e.to) == 1;
    });
  }
  for (const char* op : {"distance<=", "distance>="}) {
    const std::string o = op;
    if (rule.rfind(o, 0) == 0) {
      const auto n = as_integer(rule.substr(o.size()));
      if (!n || *n < 0) return Error{"'" + rule + "': the distance must be a whole number"};
      const bool le = o == "distance<=";
      const long long limit = *n;
      return Predicate([=](const Network<Pose>& net, const Edge<Pose>& e) {
        const long long d = distance(net, e);
        return le ? d <= limit : d >= limit;
      });
    }
  }
  if (rule.rfind("tag:", 0) == 0) {
    const std::string tag = rule.substr(4);
    return Predicate([=](const Network<Pose>&, const Edge<Pose>& e) { return e.tag == tag; });
  }
  if (rule.rfind("name:", 0) == 0) {
    const std::string glob = rule.substr(5);
    return Predicate([=](const Network<Pose>&, const Edge<Pose>& e) {
      return fnmatch(glob.c_str(), e.name.c_str(), 0) == 0;
    });
  }
  if (rule == "kind:sensing" || rule == "kind:at") {
    const AtKind k = rule == "kind:sensing" ? AtKind::kSensing : AtKind::kAt;
    return Predicate([=](const Network<Pose>&, const Edge<Pose>& e) { return e.kind == k; });
  }
  return Error{"unknown rule '" + rule +
               "' (rules: consecutive, distance<=N, distance>=N, tag:TAG, name:GLOB, "
               "kind:sensing, kind:at, rest)"};
}

template <class Pose>
void scale_edge(Edge<Pose>& e, const Edge<Pose>& original, double s) {
  e.at.cov = original.at.cov * s;
  if (e.file_noise) e.file_noise->information = original.file_noise->information / s;
}

// Per AT at a solution: eᵀWe, the redundancy dᵢ − tr(W J Σ Jᵀ), and the data-snooping statistic
// eᵀQ⁺e with Q = W⁻¹ − J Σ Jᵀ and its rank.
struct AtAnalysis {
  double omega = 0.0, redundancy = 0.0, snooping = 0.0;
  int rank = 0;
};

template <class Pose>
Expected<std::vector<AtAnalysis>> analyse(const Network<Pose>& net, const Estimate<Pose>& est) {
  constexpr int B = Pose::kDof;
  using Mat = typename Pose::Covariance;
  auto m = Marginals<Pose>::compute(net, est);
  if (!m) return m.error();
  m->all_covariances();  // the inverse subset: every AT's frame pair is on its pattern
  std::vector<AtAnalysis> out(net.at_count());
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    typename Pose::Jacobian Ji, Jj;
    const typename Pose::Tangent err =
        measurement_error(e.at.mean, est.poses[e.from], est.poses[e.to], &Ji, &Jj);
    const Mat W = detail::edge_weight(e).information;
    const Mat Sff = m->covariance(e.from), Stt = m->covariance(e.to);
    const Mat Sft = m->cross_covariance(e.from, e.to);
    const Mat JSJ = Ji * Sff * Ji.transpose() + Ji * Sft * Jj.transpose() +
                    Jj * Sft.transpose() * Ji.transpose() + Jj * Stt * Jj.transpose();
    AtAnalysis& a = out[k];
    a.omega = err.dot(W * err);
    a.redundancy = B - (W * JSJ).trace();
    const Mat Winv = W.ldlt().solve(Mat::Identity());
    Mat Q = Winv - JSJ;
    Q = 0.5 * (Q + Q.transpose()).eval();
    Eigen::SelfAdjointEigenSolver<Mat> es(Q);
    const double floor = 1e-9 * Winv.diagonal().maxCoeff();
    for (int i = 0; i < B; ++i) {
      const double l = es.eigenvalues()(i);
      if (l > floor) {
        const double u = es.eigenvectors().col(i).dot(err);
        a.snooping += u * u / l;
        ++a.rank;
      }
    }
  }
  return out;
}

// The Helmert matrix of the groups' variance components at unit relative scales,
// H_gh = tr(W_g Q W_h Q) with Q the residuals' covariance, whose inverse times 2 is the
// estimates' covariance. With A = J Σ Jᵀ: W_g Q = P_g − W_g A, so
// H_gh = δ_gh (2 r_g − m_g) + tr(Σ N_g Σ N_h), N_g = Σ_{i∈g} Jᵢᵀ Wᵢ Jᵢ. The traces are estimated
// with Rademacher probes z (Hutchinson): zᵀ Σ N_g Σ N_h z = (Σz)ᵀ N_g (Σ N_h z), one solve with
// the factor of N for Σz and one per group, so a few hundred solves in all.
template <class Pose>
Expected<Eigen::MatrixXd> helmert_matrix(const Network<Pose>& net, const Estimate<Pose>& est,
                                         const std::vector<int>& group_of,
                                         const std::vector<char>& excluded, int G,
                                         const std::vector<double>& redundancy) {
  constexpr int B = Pose::kDof;
  auto w = detail::weights_of(net);
  if (!w) return w.error();
  const detail::Index ix = detail::index_frames(net.frame_count(), est.reference);
  detail::NormalEquations<Pose> ne(net, ix, w.value());
  ne.linearise(est.poses, RobustLoss::kNone, 1.0);
  if (Status s = ne.chol.factorize(); !s) return Error{s.message()};
  const int n = B * ix.free;
  std::vector<typename Pose::Jacobian> Ji(net.at_count()), Jj(net.at_count());
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    measurement_error(e.at.mean, est.poses[e.from], est.poses[e.to], &Ji[k], &Jj[k]);
  }
  // y = N_g x for every group at once (one pass over the ATs).
  auto apply = [&](const Eigen::VectorXd& x) {
    std::vector<Eigen::VectorXd> y(G, Eigen::VectorXd::Zero(n));
    for (AtId k = 0; k < net.at_count(); ++k) {
      const int g = group_of[k];
      if (g < 0 || excluded[k]) continue;
      const int i = ix.block[net.at(k).from], j = ix.block[net.at(k).to];
      typename Pose::Tangent v = Pose::Tangent::Zero();
      if (i >= 0) v += Ji[k] * x.template segment<B>(B * i);
      if (j >= 0) v += Jj[k] * x.template segment<B>(B * j);
      const typename Pose::Tangent wv = w->information[k] * v;
      if (i >= 0) y[g].template segment<B>(B * i) += Ji[k].transpose() * wv;
      if (j >= 0) y[g].template segment<B>(B * j) += Jj[k].transpose() * wv;
    }
    return y;
  };
  constexpr int kProbes = 128;
  Rng rng(20261215);
  Eigen::MatrixXd T = Eigen::MatrixXd::Zero(G, G);
  for (int p = 0; p < kProbes; ++p) {
    Eigen::VectorXd z(n);
    for (int r = 0; r < n; ++r) z(r) = rng.uniform() < 0.5 ? -1.0 : 1.0;
    const Eigen::VectorXd u = ne.chol.solve(z);
    const auto Nz = apply(z);
    std::vector<Eigen::VectorXd> a(G);
    for (int h = 0; h < G; ++h) a[h] = ne.chol.solve(Nz[h]);
    for (int h = 0; h < G; ++h) {
      const auto Na = apply(a[h]);
      for (int g = 0; g < G; ++g) T(g, h) += u.dot(Na[g]);
    }
  }
  T /= kProbes;
  Eigen::MatrixXd H = 0.5 * (T + T.transpose());
  std::vector<int> m(G, 0);
  for (AtId k = 0; k < net.at_count(); ++k)
    if (group_of[k] >= 0 && !excluded[k]) m[group_of[k]] += B;
  for (int g = 0; g < G; ++g) H(g, g) += 2.0 * redundancy[g] - m[g];
  return H;
}

// A redundancy below this is none: the group's ATs are bridges (or nearly).
constexpr double kMinRedundancy = 1e-3;
constexpr double kExcludedScale = 1e12;  // an excluded AT's weight is effectively zero

}  // namespace

template <class Pose>
Expected<std::vector<AtGroup>> at_groups(const Network<Pose>& net, const std::string& spec) {
  using Predicate = std::function<bool(const Network<Pose>&, const Edge<Pose>&)>;
  std::vector<AtGroup> groups;
  std::vector<Predicate> rules;
  int rest = -1;
  std::set<std::string> names;
  size_t start = 0;
  while (start <= spec.size()) {
    size_t end = spec.find(';', start);
    if (end == std::string::npos) end = spec.size();
    const std::string item = trim(spec.substr(start, end - start));
    start = end + 1;
    if (item.empty()) continue;
    const auto eq = item.find('=');
    if (eq == std::string::npos) {
      return Error{"group '" + item + "': expected NAME=RULE"};
    }
    AtGroup g;
    g.name = trim(item.substr(0, eq));
    g.rule = trim(item.substr(eq + 1));
    if (g.name.empty()) return Error{"group '" + item + "': the name is empty"};
    if (!names.insert(g.name).second) return Error{"group '" + g.name + "' is named twice"};
    if (g.rule == "rest") {
      if (rest >= 0) return Error{"only one group may be 'rest'"};
      rest = static_cast<int>(groups.size());
      rules.emplace_back();
    } else {
      auto r = rule_of<Pose>(g.rule);
      if (!r) return Error{"group '" + g.name + "': " + r.error().message};
      rules.push_back(std::move(r).value());
    }
    groups.push_back(std::move(g));
  }
  if (groups.empty()) return Error{"no groups in '" + spec + "'"};
  for (AtId k = 0; k < net.at_count(); ++k) {
    int chosen = rest;
    for (size_t g = 0; g < groups.size(); ++g) {
      if (static_cast<int>(g) != rest && rules[g](net, net.at(k))) {
        chosen = static_cast<int>(g);
        break;
      }
    }
    if (chosen >= 0) groups[chosen].ats.push_back(k);
  }
  for (const auto& g : groups) {
    if (g.ats.empty()) return Error{"group '" + g.name + "' (" + g.rule + ") matches no AT"};
  }
  return groups;
}

template <class Pose>
Expected<Calibration<Pose>> calibrate(const Network<Pose>& net, const CalibrateOptions& o) {
  constexpr int B = Pose::kDof;
  auto groups = at_groups(net, o.groups);
  if (!groups) return groups.error();
  auto weights = detail::weights_of(net);
  if (!weights) return weights.error();
  if (weights->rotations_exact) {
    return Error{"calibration needs ATs with angular error: in a network without it the "
                 "covariances are singular and the problem is linear in the translations"};
  }
  const int G = static_cast<int>(groups->size());
  std::vector<int> group_of(net.at_count(), -1);
  for (int g = 0; g < G; ++g)
    for (AtId k : (*groups)[g].ats) group_of[k] = g;

  Calibration<Pose> out;
  for (int g : group_of) out.uncalibrated += g < 0;
  EstimateOptions eo = o.estimate;
  eo.loss = RobustLoss::kNone;
  eo.on_iteration = nullptr;
  auto first = estimate(net, eo);
  if (!first) return Error{"calibrate: " + first.error().message};
  out.chi2_before = first->chi2_final;

  Network<Pose> work = net;
  std::vector<double> scale(G, 1.0);
  std::vector<char> frozen(G, 0);
  std::vector<std::string> notes(G);
  std::vector<int> measurements(G, 0);
  for (int g : group_of)
    if (g >= 0) measurements[g] += B;
  std::vector<char> excluded(net.at_count(), 0);
  int excluded_count = 0;
  Estimate<Pose> est = first.value();
  std::vector<AtAnalysis> an;
  std::vector<double> omega(G), redundancy(G);
  EstimateOptions warm = eo;
  warm.initialisation = Initialisation::kFile;
  warm.reference = est.reference;

  auto solve_scaled = [&]() -> Status {
    for (AtId k = 0; k < net.at_count(); ++k) {
      const double s = excluded[k] ? kExcludedScale : group_of[k] >= 0 ? scale[group_of[k]] : 1.0;
      scale_edge(work.ats()[k], net.at(k), s);
    }
    for (FrameId f = 0; f < work.frame_count(); ++f) work.frames()[f].initial = est.poses[f];
    auto e = estimate(work, warm);
    if (!e) return Error{"calibrate: " + e.error().message};
    est = std::move(e).value();
    auto a = analyse(work, est);
    if (!a) return Error{"calibrate: " + a.error().message};
    an = std::move(a).value();
    std::fill(omega.begin(), omega.end(), 0.0);
    std::fill(redundancy.begin(), redundancy.end(), 0.0);
    for (AtId k = 0; k < net.at_count(); ++k) {
      if (excluded[k] || group_of[k] < 0) continue;
      omega[group_of[k]] += an[k].omega;
      redundancy[group_of[k]] += an[k].redundancy;
    }
    return {};
  };

  // Rounds of scale iterations with data snooping in between. While ATs are still being left
  // out a round stops at a loose tolerance (the scales only need to be near for the test); the
  // last round, after which nothing more is flagged, runs to the full tolerance.
  bool tight = !o.exclude_outliers;
  while (true) {
    const double tolerance = tight ? o.tolerance : std::max(o.tolerance, 1e-2);
    bool round_converged = false;
    for (int it = 0; it < o.max_iterations; ++it) {
      if (Status s = solve_scaled(); !s) return Error{s.message()};
      ++out.iterations;
      double deviation = 0.0;
      for (int g = 0; g < G; ++g) {
        if (frozen[g]) continue;
        // No redundancy, or an estimate running to zero (its redundancy shrinks with it): the
        // log cannot tell this group's noise apart. It keeps its declared noise and the other
        // groups are estimated with it fixed.
        if (redundancy[g] < std::max(kMinRedundancy, 1e-3 * measurements[g])) {
          frozen[g] = 1;
          notes[g] = scale[g] == 1.0 ? "no redundancy: its ATs are bridges (a tree has none)"
                                     : "its estimate runs to zero: the log cannot tell this "
                                       "group's noise from the others'; kept as declared";
          scale[g] = 1.0;
          deviation = 1.0;  // the others again, with it fixed
          continue;
        }
        const double ratio = std::max(omega[g] / redundancy[g], 1e-12);
        deviation = std::max(deviation, std::abs(ratio - 1.0));
        scale[g] = std::max(scale[g] * ratio, 1e-12);
      }
      if (o.on_iteration) o.on_iteration(out.iterations, scale);
      if (deviation < tolerance) {
        round_converged = true;
        break;
      }
    }
    out.converged = round_converged;
    if (!o.exclude_outliers) break;
    if (excluded_count >= o.max_excluded) {
      out.exclusion_limit_reached = true;
      if (tight) break;
      tight = true;
      continue;
    }
    // Data snooping at the current scales. Each of the m tests is at 1 − (1 − p)/m
    // (Bonferroni), so that all correct ATs pass with probability p. Left out in this round:
    // the flagged ATs within a factor 2 of the worst one's ratio to its limit.
    const double per_test = 1.0 - (1.0 - o.outlier_probability) / std::max(1, net.at_count());
    std::vector<std::pair<double, AtId>> flagged;
    for (AtId k = 0; k < net.at_count(); ++k) {
      if (excluded[k] || an[k].rank == 0) continue;
      const double ratio = an[k].snooping / chi2_quantile(per_test, an[k].rank);
      if (ratio > 1.0) flagged.emplace_back(ratio, k);
    }
    if (flagged.empty()) {
      if (tight) break;
      tight = true;
      continue;
    }
    std::sort(flagged.rbegin(), flagged.rend());
    for (const auto& [ratio, k] : flagged) {
      if (ratio < 0.5 * flagged.front().first || excluded_count >= o.max_excluded) break;
      const auto& e = net.at(k);
      excluded[k] = 1;
      ++excluded_count;
      out.excluded.push_back(
          e.name + " (" + net.frame(e.from).name + " -> " + net.frame(e.to).name +
          (e.line ? ", line " + std::to_string(e.line) : std::string()) + "): T " +
          std::to_string(an[k].snooping) + " above " +
          std::to_string(chi2_quantile(per_test, an[k].rank)));
    }
    tight = false;
  }

  // The final scales, solved once more for the reported χ² and degrees of freedom.
  if (Status s = solve_scaled(); !s) return Error{s.message()};
  out.chi2_after = 0.0;
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (!excluded[k]) out.chi2_after += an[k].omega;
  }
  out.dof = degrees_of_freedom(work, est) - B * excluded_count;
  // The estimates' covariance, 2 H⁻¹ (relative), over the estimable groups: their effective
  // degrees of freedom 1/(H⁻¹)_gg give the intervals. Groups share the degrees of freedom (r_g
  // grows with s_g), so these are wider than χ² with r_g; without coupling they are equal.
  std::vector<int> est_groups;
  for (int g = 0; g < G; ++g)
    if (!frozen[g]) est_groups.push_back(g);
  std::vector<double> effective(G, 0.0);
  if (!est_groups.empty()) {
    auto H = helmert_matrix(work, est, group_of, excluded, G, redundancy);
    if (!H) return Error{"calibrate: " + H.error().message};
    Eigen::MatrixXd He(est_groups.size(), est_groups.size());
    for (size_t a = 0; a < est_groups.size(); ++a)
      for (size_t b = 0; b < est_groups.size(); ++b)
        He(a, b) = (*H)(est_groups[a], est_groups[b]);
    Eigen::LDLT<Eigen::MatrixXd> ldlt(He);
    const Eigen::MatrixXd Hinv = ldlt.solve(Eigen::MatrixXd::Identity(He.rows(), He.cols()));
    for (size_t a = 0; a < est_groups.size(); ++a) {
      const double nu = 1.0 / Hinv(a, a);
      // A Helmert matrix that is not positive definite (too few probes for a tiny group): the
      // group's own redundancy, the uncoupled value.
      const int g = est_groups[a];
      effective[g] = ldlt.info() == Eigen::Success && ldlt.isPositive() && std::isfinite(nu) &&
                             nu > 0.0 && nu <= redundancy[g] * 1.0001
                         ? nu
                         : redundancy[g];
    }
  }
  out.network = net;
  for (int g = 0; g < G; ++g) {
    GroupCalibration c;
    c.name = (*groups)[g].name;
    c.rule = (*groups)[g].rule;
    c.ats = static_cast<int>((*groups)[g].ats.size());
    c.redundancy = redundancy[g];
    c.estimable = !frozen[g];
    c.note = notes[g];
    if (c.estimable) {
      const double nu = effective[g];
      c.effective_dof = nu;
      c.scale = scale[g];
      c.ci95_low = scale[g] * nu / chi2_quantile(0.975, nu);
      c.ci95_high = scale[g] * nu / chi2_quantile(0.025, nu);
      for (AtId k : (*groups)[g].ats) scale_edge(out.network.ats()[k], net.at(k), scale[g]);
    }
    out.groups.push_back(std::move(c));
  }
  return out;
}

#define ATNET_INSTANTIATE(Pose)                                                            \
  template Expected<std::vector<AtGroup>> at_groups(const Network<Pose>&,                  \
                                                    const std::string&);                   \
  template Expected<Calibration<Pose>> calibrate(const Network<Pose>&, const CalibrateOptions&);
ATNET_INSTANTIATE(Pose2)
ATNET_INSTANTIATE(Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::graph
