// Internal to libgraph: the recursive estimator's measurement models — an AT (g2o's error), an
// AT in a map without angular error (the translation-only model shared with the batch
// estimator), and a range-bearing sensing (Appendix B's polar mapping) — each a term of the least
// squares problem with its information W = U Uᵀ, linearised at given poses.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <limits>
#include <vector>

#include "atnet/angle.hpp"
#include "atnet/covariance.hpp"
#include "atnet/gaussian.hpp"
#include "atnet/polar.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/network/residual.hpp"
#include "batch/problem.hpp"

namespace atnet::graph::detail {

// One term: an AT (or, in a map without angular error, its translation part) or a polar
// sensing, with its information W = U Uᵀ.
template <class Pose>
struct Factor {
  bool polar = false;
  FrameId i = -1, j = -1;
  Pose z;                  // AT
  Eigen::VectorXd p;       // polar observation
  Eigen::MatrixXd W, U;
};

// Polar differences: the angles (every component but the range) wrapped.
inline Eigen::VectorXd polar_difference(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  Eigen::VectorXd d = a - b;
  for (int k = 1; k < d.size(); ++k) d(k) = wrap_angle(d(k));
  return d;
}

// The polar model is for maps with angular error; without, a polar sensing is mapped to an AT.
inline const char* const kPolarInLinearMap =
    "a polar sensing is nonlinear in a map without angular error: map it to an AT first "
    "(atnet::polar_to_cartesian, Appendix B) and use sense()";

// What the polar model needs of a range-bearing sensing: kT components, a positive-definite
// covariance, a finite observation with a positive range.
template <class Pose>
Status check_polar_sensing(const PolarSensing& s) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  if (s.z.size() != kT || s.cov.rows() != kT || s.cov.cols() != kT)
    return Error{"a polar sensing has " + std::to_string(kT) + " components here"};
  if (Status st = check_positive_definite(s.cov); !st)
    return Error{"polar sensing covariance: " + st.message()};
  if (!s.z.allFinite() || s.z(0) <= 0.0) return Error{"a polar sensing needs a range > 0"};
  return {};
}

inline Eigen::MatrixXd lower_cholesky(const Eigen::MatrixXd& W) {
  return Eigen::MatrixXd(W.llt().matrixL());
}

// e, ∂e/∂δi, ∂e/∂δj of a factor at poses xs (per frame); `linear`: the map has no angular error
// and the state holds translations only.
template <class Pose>
void linearise(const Factor<Pose>& f, const std::vector<Pose>& xs, bool linear, Eigen::VectorXd& e,
               Eigen::MatrixXd& Ji, Eigen::MatrixXd& Jj) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  const Pose& xi = xs[f.i];
  const Pose& xj = xs[f.j];
  if (f.polar) {
    typename Pose::Jacobian Da, Db;
    const Pose d = between(xi, xj, &Da, &Db);
    Eigen::MatrixXd H;
    const Eigen::VectorXd h = polar_of(Eigen::VectorXd(d.translation()), &H);
    e = polar_difference(h, f.p);
    Ji = H * Da.template topRows<kT>();
    Jj = H * Db.template topRows<kT>();
    return;
  }
  if (linear) {
    const auto m = translation_model(f.z, xi);
    e = m.A * (xj.translation() - xi.translation()) - m.b;
    Ji = -m.A;
    Jj = m.A;
    return;
  }
  typename Pose::Jacobian A, C;
  e = measurement_error(f.z, xi, xj, &A, &C);
  Ji = A;
  Jj = C;
}

// Section 6.2's χ² gate of an AT's innovation ν = z ⊖ ẑ with covariance S at `probability`. In a
// map without angular error the rotations are exact: the gate is on the translation, and a
// rotation that differs from the map's fails it (d² infinite). The sensing procedure and the
// replay's loop-closure gate both judge through it.
template <class Pose>
GateResult gate_innovation(const Eigen::VectorXd& nu, const Eigen::MatrixXd& S, bool linear,
                           double probability) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3, kR = Pose::kDof - kT;
  if (!linear) return chi2_gate(nu, S, probability);
  GateResult g = chi2_gate(nu.head(kT), S.topLeftCorner(kT, kT), probability);
  if (nu.tail(kR).norm() > 1e-9) {
    g.accepted = false;
    g.distance_squared = std::numeric_limits<double>::infinity();
  }
  return g;
}

// Do several sensings of one relation agree with each other? Their differences ν_k from their
// merge, weighted by their own covariances: Σ ν_kᵀ C_k⁻¹ ν_k is χ² with (n − 1)·d degrees of
// freedom when they measure one relation with the noise they claim (d: the dimension of a
// sensing; in a map without angular error the translation's, the exactly known rotations having
// to agree). One sensing agrees with itself.
template <class Pose>
GateResult agreement(const std::vector<Eigen::VectorXd>& nu, const std::vector<Eigen::MatrixXd>& cov,
                     bool linear, double probability) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3, kR = Pose::kDof - kT;
  GateResult g;
  g.accepted = true;
  if (nu.size() < 2) return g;
  const int d = linear ? kT : static_cast<int>(nu.front().size());
  for (std::size_t k = 0; k < nu.size(); ++k) {
    const Eigen::VectorXd v = linear ? Eigen::VectorXd(nu[k].head(kT)) : nu[k];
    const Eigen::MatrixXd C = linear ? Eigen::MatrixXd(cov[k].topLeftCorner(kT, kT)) : cov[k];
    g.distance_squared += v.dot(C.ldlt().solve(v));
    if (linear && nu[k].tail(kR).norm() > 1e-9) g.distance_squared = std::numeric_limits<double>::infinity();
  }
  g.threshold = chi2_quantile(probability, static_cast<int>(nu.size() - 1) * d);
  g.accepted = g.distance_squared <= g.threshold;
  return g;
}

}  // namespace atnet::graph::detail
