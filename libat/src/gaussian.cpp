#include "atnet/gaussian.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

namespace atnet {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// ln Γ(a) for a > 0. std::lgamma also writes the sign of Γ to the global signgam, a data race
// when several threads test χ² at once (the map service's readers): glibc's lgamma_r keeps it.
double log_gamma(double a) {
#if defined(__GLIBC__)
  int sign = 0;
  return ::lgamma_r(a, &sign);
#else
  return std::lgamma(a);
#endif
}

// Series Σ xⁿ/(a(a+1)…(a+n)) for P(a, x), good for x < a + 1.
double gamma_p_series(double a, double x) {
  double term = 1.0 / a, sum = term;
  for (int n = 1; n < 10000; ++n) {
    term *= x / (a + n);
    sum += term;
    if (std::abs(term) < std::abs(sum) * 1e-17) break;
  }
  return sum * std::exp(-x + a * std::log(x) - log_gamma(a));
}

// Continued fraction for Q(a, x) = 1 − P(a, x) (modified Lentz), good for x ≥ a + 1.
double gamma_q_fraction(double a, double x) {
  constexpr double kTiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / kTiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 10000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::abs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < 1e-16) break;
  }
  return std::exp(-x + a * std::log(x) - log_gamma(a)) * h;
}

double chi2_pdf(double x, double n) {
  if (x <= 0.0) return n == 2 ? 0.5 : 0.0;
  const double a = 0.5 * n;
  return std::exp((a - 1.0) * std::log(x) - 0.5 * x - a * std::numbers::ln2 - log_gamma(a));
}

double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::numbers::sqrt2); }

double normal_pdf(double x) { return std::exp(-0.5 * x * x) / std::sqrt(2.0 * std::numbers::pi); }

double cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

double signed_area(const Polygon& p) {
  double s = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) s += cross(p[i], p[(i + 1) % p.size()]);
  return 0.5 * s;
}

// Gauss–Legendre nodes and weights on [−1, 1], computed once by Newton's method.
struct GaussLegendre {
  static constexpr int kN = 24;
  std::array<double, kN> x{}, w{};
  GaussLegendre() {
    for (int i = 0; i < kN; ++i) {
      double z = std::cos(std::numbers::pi * (i + 0.75) / (kN + 0.5)), dp = 0.0;
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = z;
        for (int k = 2; k <= kN; ++k) {
          const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
          p0 = p1;
          p1 = p2;
        }
        dp = kN * (z * p1 - p0) / (z * z - 1.0);
        const double dz = p1 / dp;
        z -= dz;
        if (std::abs(dz) < 1e-16) break;
      }
      x[i] = z;
      w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
  }
};

// The interval of `s` for which a + s·u lies inside the convex polygon (empty: lo > hi).
std::pair<double, double> clip_line(const Polygon& p, const Eigen::Vector2d& a,
                                    const Eigen::Vector2d& u) {
  const double orient = signed_area(p) > 0.0 ? 1.0 : -1.0;
  double lo = -kInf, hi = kInf;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector2d e = p[(i + 1) % p.size()] - p[i];
    // Inside: orient · cross(e, x − p_i) ≥ 0.
    const double c0 = orient * cross(e, a - p[i]);
    const double c1 = orient * cross(e, u);
    if (c1 == 0.0) {
      if (c0 < 0.0) return {1.0, 0.0};
    } else if (c1 > 0.0) {
      lo = std::max(lo, -c0 / c1);
    } else {
      hi = std::min(hi, -c0 / c1);
    }
  }
  return {lo, hi};
}

}  // namespace

double regularized_gamma_p(double a, double x) {
  if (!(a > 0.0) || std::isnan(x)) return std::numeric_limits<double>::quiet_NaN();
  if (x <= 0.0) return 0.0;
  if (x == kInf) return 1.0;
  if (x < a + 1.0) return gamma_p_series(a, x);
  return 1.0 - gamma_q_fraction(a, x);
}

double chi2_cdf(double x, double n) { return regularized_gamma_p(0.5 * n, 0.5 * x); }

double chi2_quantile(double p, double n) {
  if (!(n > 0.0) || !std::isfinite(n) || !(p >= 0.0) || !(p < 1.0)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  if (p == 0.0) return 0.0;
  if (n == 2) return -2.0 * std::log1p(-p);
  // Bracket, then safeguarded Newton.
  double lo = 0.0, hi = std::max(1.0, n);
  while (chi2_cdf(hi, n) < p) lo = hi, hi *= 2.0;
  double x = 0.5 * (lo + hi);
  for (int it = 0; it < 200; ++it) {
    const double f = chi2_cdf(x, n) - p;
    if (f > 0.0)
      hi = x;
    else
      lo = x;
    const double pdf = chi2_pdf(x, n);
    double next = pdf > 0.0 ? x - f / pdf : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - x) <= 1e-15 * std::max(1.0, x)) return next;
    x = next;
  }
  return x;
}

Eigen::MatrixXd marginal(const Eigen::MatrixXd& C, std::span<const int> components) {
  const int m = static_cast<int>(components.size());
  Eigen::MatrixXd M(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) M(i, j) = C(components[i], components[j]);
  return M;
}

double mahalanobis_squared(const Eigen::VectorXd& d, const Eigen::MatrixXd& C) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (C + C.transpose()));
  const Eigen::VectorXd lambda = es.eigenvalues();
  const double lmax = std::max(lambda.maxCoeff(), 0.0);
  const Eigen::VectorXd proj = es.eigenvectors().transpose() * d;
  const double dnorm = d.norm();
  double m2 = 0.0;
  for (int i = 0; i < lambda.size(); ++i) {
    if (lambda(i) > 1e-12 * lmax && lambda(i) > 0.0) {
      m2 += proj(i) * proj(i) / lambda(i);
    } else if (std::abs(proj(i)) > 1e-12 * std::max(1.0, dnorm)) {
      return kInf;  // a deviation in a direction claimed exact
    }
  }
  return m2;
}

Ellipse error_ellipse(const Eigen::Vector2d& center, const Eigen::Matrix2d& C, double probability) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(0.5 * (C + C.transpose()));
  Ellipse e;
  e.center = center;
  e.confidence = probability;
  e.k = std::sqrt(chi2_quantile(probability, 2));
  const Eigen::Vector2d lambda = es.eigenvalues().cwiseMax(0.0);  // ascending
  e.half_major = e.k * std::sqrt(lambda(1));
  e.half_minor = e.k * std::sqrt(lambda(0));
  const Eigen::Vector2d v = es.eigenvectors().col(1);
  double angle = std::atan2(v.y(), v.x());
  if (angle > std::numbers::pi / 2) angle -= std::numbers::pi;
  if (angle <= -std::numbers::pi / 2) angle += std::numbers::pi;
  e.angle = angle;
  return e;
}

Ellipsoid error_ellipsoid(const Eigen::Vector3d& center, const Eigen::Matrix3d& C,
                          double probability) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(0.5 * (C + C.transpose()));
  Ellipsoid e;
  e.center = center;
  e.confidence = probability;
  e.k = std::sqrt(chi2_quantile(probability, 3));
  for (int i = 0; i < 3; ++i) {
    e.half_axes(i) = e.k * std::sqrt(std::max(es.eigenvalues()(2 - i), 0.0));
    e.axes.col(i) = es.eigenvectors().col(2 - i);
  }
  if (e.axes.determinant() < 0.0) e.axes.col(2) = -e.axes.col(2);
  return e;
}

GateResult chi2_gate(const Eigen::VectorXd& innovation, const Eigen::MatrixXd& C,
                     double probability) {
  GateResult g;
  g.distance_squared = mahalanobis_squared(innovation, C);
  g.threshold = chi2_quantile(probability, static_cast<int>(innovation.size()));
  g.accepted = g.distance_squared <= g.threshold;
  return g;
}

Status check_convex_polygon(const Polygon& p) {
  if (p.size() < 3) return Error{"polygon has " + std::to_string(p.size()) + " vertices; needs 3"};
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (!p[i].allFinite()) return Error{"polygon vertex " + std::to_string(i) + " is not finite"};
  }
  const double area = signed_area(p);
  if (!(std::abs(area) > 0.0)) return Error{"polygon has zero area"};
  const double orient = area > 0.0 ? 1.0 : -1.0;
  double turning = 0.0;
  const std::size_t n = p.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d e0 = p[(i + 1) % n] - p[i];
    const Eigen::Vector2d e1 = p[(i + 2) % n] - p[(i + 1) % n];
    const double c = orient * cross(e0, e1);
    const double scale = e0.norm() * e1.norm();
    if (c < -1e-12 * scale) {
      return Error{"polygon is not convex at vertex " + std::to_string((i + 1) % n)};
    }
    turning += std::atan2(orient * cross(e0, e1), e0.dot(e1));
  }
  if (std::abs(turning - 2.0 * std::numbers::pi) > 1e-6) {
    return Error{"polygon winds more than once (self-intersecting)"};
  }
  return {};
}

Expected<bool> ellipse_inside_polygon(const Eigen::Vector2d& mean, const Eigen::Matrix2d& C,
                                      double probability, const Polygon& p) {
  if (Status s = check_convex_polygon(p); !s) return Error{s.message()};
  if (!(probability >= 0.0 && probability < 1.0)) return Error{"probability must be in [0, 1)"};
  const double k = std::sqrt(chi2_quantile(probability, 2));
  const double orient = signed_area(p) > 0.0 ? 1.0 : -1.0;
  const Eigen::Matrix2d Cs = 0.5 * (C + C.transpose());
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector2d e = p[(i + 1) % p.size()] - p[i];
    const Eigen::Vector2d n = orient * Eigen::Vector2d(e.y(), -e.x());  // outward
    const double reach = n.dot(mean - p[i]) + k * std::sqrt(std::max(n.dot(Cs * n), 0.0));
    if (reach > 0.0) return false;
  }
  return true;
}

Expected<double> probability_in_polygon(const Eigen::Vector2d& mean, const Eigen::Matrix2d& C,
                                        const Polygon& p) {
  if (Status s = check_convex_polygon(p); !s) return Error{s.message()};
  if (!mean.allFinite() || !C.allFinite()) return Error{"mean or covariance is not finite"};
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(0.5 * (C + C.transpose()));
  const Eigen::Vector2d lambda = es.eigenvalues();
  const Eigen::Matrix2d U = es.eigenvectors();
  const double lmax = std::max(lambda(1), 0.0);
  const bool null0 = !(lambda(0) > 1e-14 * lmax && lambda(0) > 0.0);
  const bool null1 = !(lambda(1) > 0.0);
  if (null1) {  // a point mass
    auto [lo, hi] = clip_line(p, mean, Eigen::Vector2d::UnitX());
    return (lo <= 0.0 && 0.0 <= hi) ? 1.0 : 0.0;
  }
  if (null0) {  // mass on the line mean + s·σ·u, s ~ N(0, 1)
    auto [lo, hi] = clip_line(p, mean, std::sqrt(lambda(1)) * U.col(1));
    return lo < hi ? normal_cdf(hi) - normal_cdf(lo) : 0.0;
  }
  // Whiten: z = Λ^{-1/2} Uᵀ (x − μ); the image of the polygon is convex.
  Polygon w(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector2d r = U.transpose() * (p[i] - mean);
    w[i] = {r.x() / std::sqrt(lambda(0)), r.y() / std::sqrt(lambda(1))};
  }
  std::vector<double> breaks;
  for (const auto& v : w) breaks.push_back(v.x());
  std::sort(breaks.begin(), breaks.end());
  constexpr double kCut = 9.0;  // Φ(−9) ≈ 1e-19
  static const GaussLegendre gl;
  double total = 0.0;
  for (std::size_t b = 0; b + 1 < breaks.size(); ++b) {
    const double a0 = std::max(breaks[b], -kCut), a1 = std::min(breaks[b + 1], kCut);
    if (!(a1 > a0)) continue;
    const int pieces = static_cast<int>(std::ceil((a1 - a0) / 0.5));
    const double h = (a1 - a0) / pieces;
    for (int k = 0; k < pieces; ++k) {
      const double c = a0 + (k + 0.5) * h;
      for (int i = 0; i < GaussLegendre::kN; ++i) {
        const double z1 = c + 0.5 * h * gl.x[i];
        auto [lo, hi] = clip_line(w, Eigen::Vector2d(z1, 0.0), Eigen::Vector2d::UnitY());
        if (lo < hi)
          total += 0.5 * h * gl.w[i] * normal_pdf(z1) * (normal_cdf(hi) - normal_cdf(lo));
      }
    }
  }
  return std::clamp(total, 0.0, 1.0);
}

}  // namespace atnet
