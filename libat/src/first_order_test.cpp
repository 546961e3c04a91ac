#include "atnet/first_order_test.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "atnet/gaussian.hpp"

namespace atnet {
namespace {

template <class Pose>
const char* component_name(int i) {
  static const char* k2[] = {"x", "y", "θ"};
  static const char* k3[] = {"x", "y", "z", "φx", "φy", "φz"};
  return Pose::kDof == 3 ? k2[i] : k3[i];
}

std::string num(double v, int digits = 3) {
  char b[32];
  std::snprintf(b, sizeof b, "%.*g", digits, v);
  return b;
}

}  // namespace

template <class Pose>
FirstOrderTest<Pose> test_first_order(const ApproxTransform<Pose>& fo,
                                      std::span<const Pose> samples) {
  constexpr int d = Pose::kDof;
  using Vec = typename Pose::Tangent;
  using Mat = typename Pose::Covariance;
  FirstOrderTest<Pose> t;
  const std::size_t n = samples.size();
  t.samples = n;
  if (n < 10) {
    t.failures.push_back("too few samples (" + std::to_string(n) + ") to test first order");
    return t;
  }
  std::vector<Vec> delta(n);
  Vec mean = Vec::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    delta[k] = minus(samples[k], fo.mean);
    mean += delta[k];
  }
  mean /= static_cast<double>(n);
  Mat S = Mat::Zero();
  for (const Vec& v : delta) S += (v - mean) * (v - mean).transpose();
  S /= static_cast<double>(n - 1);
  t.sampled_covariance = S;
  const Mat& C = fo.cov;
  const Eigen::LDLT<Mat> ldlt(C);
  const Vec sd = C.diagonal().cwiseMax(0.0).cwiseSqrt();
  const double N = static_cast<double>(n);

  // The mean.
  for (int i = 0; i < d; ++i) t.mean_offset_sigmas(i) = sd(i) > 0 ? mean(i) / sd(i) : 0.0;
  t.mean_chi2 = N * mean.dot(ldlt.solve(mean));
  const double mean_limit = chi2_quantile(0.999, d);
  if (t.mean_chi2 > mean_limit && t.mean_offset_sigmas.cwiseAbs().maxCoeff() > 0.2) {
    int i = 0;
    t.mean_offset_sigmas.cwiseAbs().maxCoeff(&i);
    t.failures.push_back(std::string("the mean is off: ") + component_name<Pose>(i) + " by " +
                         num(t.mean_offset_sigmas(i)) + " first-order standard deviations");
  }

  // The covariance, entry by entry, with standard errors from the fourth moments:
  // Var(Ŝᵢⱼ) ≈ (E[(δᵢδⱼ)²] − Sᵢⱼ²) / N about the sample mean.
  Mat se = Mat::Zero();
  for (const Vec& v : delta) {
    const Vec c = v - mean;
    se += (c * c.transpose()).cwiseAbs2();
  }
  se = ((se / N) - S.cwiseAbs2()).cwiseMax(0.0) / N;
  se = se.cwiseSqrt();
  for (int i = 0; i < d; ++i) {
    t.variance_ratio(i) = C(i, i) > 0 ? S(i, i) / C(i, i) : (S(i, i) > 0 ? INFINITY : 1.0);
    const bool significant = std::abs(S(i, i) - C(i, i)) > 4 * se(i, i);
    if (significant && std::abs(t.variance_ratio(i) - 1.0) > 0.1) {
      t.failures.push_back(std::string(component_name<Pose>(i)) + "'s variance is " +
                           num(t.variance_ratio(i)) + " times first order's");
    }
  }
  const Vec ssd = S.diagonal().cwiseMax(0.0).cwiseSqrt();
  for (int i = 0; i < d; ++i) {
    for (int j = 0; j < d; ++j) {
      const double rs = ssd(i) > 0 && ssd(j) > 0 ? S(i, j) / (ssd(i) * ssd(j)) : 0.0;
      const double rc = sd(i) > 0 && sd(j) > 0 ? C(i, j) / (sd(i) * sd(j)) : 0.0;
      t.correlation_difference(i, j) = i == j ? 0.0 : rs - rc;
      if (j <= i) continue;
      const double entry_se = ssd(i) > 0 && ssd(j) > 0 ? se(i, j) / (ssd(i) * ssd(j)) : 0.0;
      if (std::abs(rs - rc) > 0.1 && std::abs(rs - rc) > 4 * entry_se) {
        t.failures.push_back(std::string("the ") + component_name<Pose>(i) + "–" +
                             component_name<Pose>(j) + " correlation is " + num(rs) +
                             " where first order has " + num(rc));
      }
    }
  }

  // The shape: squared Mahalanobis distances under first order against χ²(d).
  std::vector<double> d2(n);
  for (std::size_t k = 0; k < n; ++k) d2[k] = delta[k].dot(ldlt.solve(delta[k]));
  double sum = 0.0;
  for (double v : d2) sum += v;
  t.mean_nees = sum / N;
  for (double P : t.probabilities) {
    const double k2 = chi2_quantile(P, d);
    const double in = static_cast<double>(std::count_if(d2.begin(), d2.end(),
                                                        [&](double v) { return v <= k2; })) / N;
    t.coverage.push_back(in);
    const double binomial_se = std::sqrt(P * (1 - P) / N);
    if (std::abs(in - P) > std::max(0.02, 4 * binomial_se)) {
      t.failures.push_back(num(100 * in, 3) + "% of the samples lie inside the first-order " +
                           num(100 * P, 3) + "% region");
    }
  }
  std::sort(d2.begin(), d2.end());
  for (std::size_t k = 0; k < n; ++k) {
    const double F = chi2_cdf(d2[k], d);
    t.ks_distance = std::max({t.ks_distance, std::abs(F - static_cast<double>(k) / N),
                              std::abs(F - static_cast<double>(k + 1) / N)});
  }
  // Kolmogorov-Smirnov at the 0.1% level (1.95/√N), and material (0.03).
  if (t.ks_distance > std::max(0.03, 1.95 / std::sqrt(N))) {
    t.failures.push_back("the Mahalanobis distances under first order are not χ²(" +
                         std::to_string(d) + ") distributed (Kolmogorov-Smirnov distance " +
                         num(t.ks_distance) + "; mean NEES " + num(t.mean_nees) + " for " +
                         std::to_string(d) + ")");
  }
  return t;
}

template FirstOrderTest<Pose2> test_first_order(const AT2&, std::span<const Pose2>);
template FirstOrderTest<Pose3> test_first_order(const AT3&, std::span<const Pose3>);

}  // namespace atnet
