#include "atnet/graph/uncertainty/trust.hpp"

#include <cmath>
#include <numbers>
#include <sstream>

#include "atnet/gaussian.hpp"
#include "batch/problem.hpp"

namespace atnet::graph {
namespace {

std::string num(double v, int precision = 4) {
  std::ostringstream os;
  os.precision(precision);
  os << v;
  return os.str();
}

}  // namespace

template <class Pose>
int degrees_of_freedom(const Network<Pose>& net, const Estimate<Pose>& est) {
  constexpr int B = Pose::kDof, kT = B == 3 ? 2 : 3;
  // The estimator's own weights: an AT carries its full dimension, or (without angular error,
  // the only case with singular covariances) its translation; so do the frames' unknowns.
  auto w = detail::weights_of(net);
  if (!w) return 0;
  int measurements = 0;
  for (AtId k = 0; k < net.at_count(); ++k) measurements += w->regular[k] ? B : kT;
  const int per_frame = w->rotations_exact ? kT : B;
  const int fixed = static_cast<int>(est.reference.size());
  return measurements - per_frame * (net.frame_count() - fixed);
}

template <class Pose>
std::vector<std::string> answer_warnings(const ApproxTransform<Pose>& a, const std::string& what,
                                         const TrustOptions& o) {
  constexpr int B = Pose::kDof, kR = B == 3 ? 1 : 3;
  const double sigma = std::sqrt(a.cov.diagonal().template tail<kR>().maxCoeff());
  std::vector<std::string> w;
  if (sigma > o.max_angle_sigma) {
    w.push_back("the angular standard deviation of " + what + " is " +
                num(sigma * 180 / std::numbers::pi, 3) + "° (more than " +
                num(o.max_angle_sigma * 180 / std::numbers::pi, 3) +
                "°, the max-angle-sigma option): past the small-error range the first-order "
                "covariance misstates the distribution (Section 6.3); check it by Monte Carlo "
                "(atnet mc; network_monte_carlo.hpp)");
  }
  return w;
}

template <class Pose>
std::optional<std::string> stop_warning(const Estimate<Pose>& est) {
  if (est.reason != StopReason::kIterationLimit) return std::nullopt;
  return "the estimator stopped at its iteration limit after " + std::to_string(est.iterations) +
         " iterations without converging: the answer is not an optimum (raise the "
         "max-iterations option; the global estimator can also start from the chordal "
         "relaxation, init chordal)";
}

template <class Pose>
std::vector<std::string> solution_warnings(const Network<Pose>& net, const Estimate<Pose>& est,
                                           const TrustOptions& o) {
  std::vector<std::string> w;
  if (auto s = stop_warning(est)) w.push_back(*s);
  const int dof = degrees_of_freedom(net, est);
  if (dof > 0) {
    const double limit = chi2_quantile(o.chi2_probability, dof);
    if (est.chi2_final > limit) {
      w.push_back("the final χ² " + num(est.chi2_final, 7) + " is implausible for " +
                  std::to_string(dof) + " degrees of freedom (above the " +
                  num(100 * o.chi2_probability, 4) + "% quantile, " + num(limit, 7) +
                  "): false ATs (wrong loop closures) are a likely cause — solve with the "
                  "outliers option to find and leave them out (estimate_without_outliers) — or "
                  "a local minimum (the certify option tells; init certified escapes one) or a "
                  "wrong noise model (check the ATs' covariances)");
    }
  }
  return w;
}

#define ATNET_INSTANTIATE(Pose)                                                                  \
  template int degrees_of_freedom(const Network<Pose>&, const Estimate<Pose>&);                \
  template std::optional<std::string> stop_warning(const Estimate<Pose>&);                     \
  template std::vector<std::string> answer_warnings(const ApproxTransform<Pose>&,              \
                                                    const std::string&, const TrustOptions&);  \
  template std::vector<std::string> solution_warnings(const Network<Pose>&, const Estimate<Pose>&, \
                                                      const TrustOptions&);
ATNET_INSTANTIATE(Pose2)
ATNET_INSTANTIATE(Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::graph
