/// @file
/// @brief Gaussian geometry (Appendix A, corrected): confidence levels, ellipses and ellipsoids,
/// Mahalanobis distance, the χ² gate, and the paper's "is the ellipse inside this region" test.
///
/// The probability mass inside the Mahalanobis radius k of an N-dimensional Gaussian is the χ²
/// CDF with N degrees of freedom at k² (the paper's printed formulas have typos; docs/maths.md):
/// N=1: erf(k/√2); N=2: 1 − exp(−k²/2); N=3: erf(k/√2) − √(2/π) k exp(−k²/2).
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

#include "atnet/expected.hpp"

namespace atnet {

/// The regularised lower incomplete gamma function P(a, x), a > 0, x ≥ 0.
double regularized_gamma_p(double a, double x);

/// The χ² CDF with n degrees of freedom at x: the probability inside Mahalanobis radius √x.
/// n need not be whole (a redundancy in variance-component estimation is not).
double chi2_cdf(double x, double n);

/// k² for probability p in n dimensions: the χ² quantile (0 ≤ p < 1, n > 0); NaN outside.
double chi2_quantile(double p, double n);

/// The covariance of the chosen components, in the order given.
Eigen::MatrixXd marginal(const Eigen::MatrixXd& C, std::span<const int> components);

/// Squared Mahalanobis distance dᵀ C⁻¹ d. A singular C is handled with its pseudo-inverse on
/// its range; a d with a component outside the range gives +∞.
double mahalanobis_squared(const Eigen::VectorXd& d, const Eigen::MatrixXd& C);

/// The 2-D error ellipse at a probability: half-axes k√λ of the 2×2 covariance and the angle of
/// the major axis from the x axis, in (−π/2, π/2].
struct Ellipse {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double half_major = 0.0;
  double half_minor = 0.0;
  double angle = 0.0;
  double confidence = 0.0;  ///< the probability it contains
  double k = 0.0;           ///< Mahalanobis radius
};
Ellipse error_ellipse(const Eigen::Vector2d& center, const Eigen::Matrix2d& C, double probability);

/// The 3-D position ellipsoid: half-axes (descending) and the rotation whose columns are the
/// corresponding axes (right-handed).
struct Ellipsoid {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Vector3d half_axes = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
  double confidence = 0.0;
  double k = 0.0;
};
Ellipsoid error_ellipsoid(const Eigen::Vector3d& center, const Eigen::Matrix3d& C,
                          double probability);

/// The observation gate of Section 6.2, step 2: accept an innovation whose squared Mahalanobis
/// distance is at most the χ² quantile of `probability` with dim(d) degrees of freedom.
struct GateResult {
  bool accepted = false;
  double distance_squared = 0.0;
  double threshold = 0.0;
};
GateResult chi2_gate(const Eigen::VectorXd& innovation, const Eigen::MatrixXd& C,
                     double probability);

/// A convex polygon in the plane, vertices in either winding order.
using Polygon = std::vector<Eigen::Vector2d>;

/// Checks the polygon has at least 3 finite vertices and is convex (collinear runs allowed, not
/// self-intersecting, non-zero area).
Status check_convex_polygon(const Polygon& polygon);

/// The paper's decision: does the `probability` confidence ellipse of N(mean, C) lie entirely
/// inside the convex polygon (a field of view, a doorway)? Exact test on the support function:
/// for every edge with outward normal n, nᵀμ + k √(nᵀCn) ≤ nᵀv. Singular C allowed.
Expected<bool> ellipse_inside_polygon(const Eigen::Vector2d& mean, const Eigen::Matrix2d& C,
                                      double probability, const Polygon& polygon);

/// The probability that N(mean, C) falls inside the convex polygon, to about 1e-10 absolute
/// (a 1-D Gauss–Legendre quadrature of the exact conditional mass). Singular C allowed (the mass
/// on a segment, or a point inside or not).
Expected<double> probability_in_polygon(const Eigen::Vector2d& mean, const Eigen::Matrix2d& C,
                                        const Polygon& polygon);

}  // namespace atnet
