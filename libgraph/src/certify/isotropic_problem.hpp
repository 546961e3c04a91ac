// Internal to libgraph: the isotropic problem of certify.hpp — each AT reduced to κ and τ, the
// data matrix M of f(X) = tr(X M Xᵀ) with X = [X_0 … X_{n−1}], X_i = [t_i R_i] (d × (1+d)), and
// the products the refinement and the certificate need (f, X M, the multipliers Λ).
//
// One AT i → j with the homogeneous matrix T̃ = [1 0; t̃ R̃] and W = diag(τ, κ I_d) contributes
// ‖(X_j − X_i T̃) W^½‖²_F: its residual's first column is t_j − t_i − R_i t̃, the others
// R_j − R_i R̃. So M_jj += W, M_ii += T̃ W T̃ᵀ, M_ij = −T̃ W and M_ji = −W T̃ᵀ.
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <utility>
#include <Eigen/Core>
#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/batch/certify.hpp"
#include "atnet/graph/network/network.hpp"
#include "batch/weights.hpp"

namespace atnet::graph::detail {

template <int D>
struct IsotropicAt {
  using Block = Eigen::Matrix<double, D + 1, D + 1>;
  int i = 0, j = 0;  // frames: from, to
  Block T = Block::Identity();
  double kappa = 0.0, tau = 0.0;
  Block weighted() const {  // T̃ W
    Block tw = T;
    tw.col(0) *= tau;
    tw.template rightCols<D>() *= kappa;
    return tw;
  }
  Eigen::Matrix<double, D + 1, 1> w() const {
    Eigen::Matrix<double, D + 1, 1> v = Eigen::Matrix<double, D + 1, 1>::Constant(kappa);
    v(0) = tau;
    return v;
  }
};

template <int D>
struct IsotropicProblem {
  using Block = Eigen::Matrix<double, D + 1, D + 1>;
  using X = Eigen::Matrix<double, D, D + 1>;  // one frame's [t R]
  using Rot = Eigen::Matrix<double, D, D>;
  int frames = 0;
  std::vector<IsotropicAt<D>> ats;
  std::vector<Block> diagonal;  // M_ii
  double scale = 0.0;           // the largest rotational diagonal entry of M

  // On blocks of any number of rows (d, or r > d in the staircase's lifted problem).
  template <class XT>
  double cost(const std::vector<XT>& x) const {
    double f = 0.0;
    for (const auto& a : ats) {
      const XT r = x[a.j] - x[a.i] * a.T;
      f += a.tau * r.col(0).squaredNorm() + a.kappa * r.template rightCols<D>().squaredNorm();
    }
    return f;
  }
  // (X M)_i, one d × (1+d) block per frame, summed from the ATs' weighted residuals
  // E = (X_j − X_i T̃) W: E at j and −E T̃ᵀ at i (the same as X M term by term, but without the
  // large terms whose sum cancels near a solution).
  template <class XT>
  std::vector<XT> times_m(const std::vector<XT>& x) const {
    std::vector<XT> out(frames, XT::Zero(x.empty() ? D : x[0].rows(), D + 1));
    for (const auto& a : ats) {
      XT e = x[a.j] - x[a.i] * a.T;
      e.col(0) *= a.tau;
      e.template rightCols<D>() *= a.kappa;
      out[a.j] += e;
      out[a.i] -= e * a.T.transpose();
    }
    return out;
  }
  // Λ_i = sym(R_iᵀ (X M)_{R_i}).
  template <class XT>
  static Rot multiplier(const XT& x, const XT& xm) {
    const Rot a = x.template rightCols<D>().transpose() * xm.template rightCols<D>();
    return 0.5 * (a + a.transpose());
  }
};

template <class Pose>
constexpr int dimension_of() {
  return Pose::kDof == 3 ? 2 : 3;
}

// The homogeneous matrix [1 0; t R] of a pose (d × d rotation).
template <class Pose>
Eigen::Matrix<double, dimension_of<Pose>() + 1, dimension_of<Pose>() + 1> homogeneous(
    const Pose& p) {
  constexpr int D = dimension_of<Pose>();
  Eigen::Matrix<double, D + 1, D + 1> T = Eigen::Matrix<double, D + 1, D + 1>::Zero();
  T(0, 0) = 1.0;
  T.template block<D, 1>(1, 0) = p.translation();
  T.template block<D, D>(1, 1) = p.rotation();
  return T;
}

// κ and τ of one AT from its information over g2o's local error, as SE-Sync's g2o reader
// reduces them; an Error naming the AT where a block is not positive definite.
template <class Pose>
Expected<std::pair<double, double>> kappa_tau(const Network<Pose>& net, const Edge<Pose>& e) {
  const EdgeWeight<Pose> w = edge_weight(e);
  auto where = [&] {
    return "AT '" + e.name + "' (" + net.frame(e.from).name + " -> " + net.frame(e.to).name +
           (e.line > 0 ? ", line " + std::to_string(e.line) : std::string()) + ")";
  };
  if (!w.regular) {
    return Error{where() + " has a singular covariance: it has no information matrix, so no "
                 "isotropic weights"};
  }
  auto iw = isotropic_weights<Pose>(w.information);
  if (!iw) return Error{where() + ": " + iw.error().message};
  return std::pair<double, double>{iw->kappa, iw->tau};
}

template <class Pose>
Expected<IsotropicProblem<dimension_of<Pose>()>> isotropic_problem(const Network<Pose>& net) {
  constexpr int D = dimension_of<Pose>();
  IsotropicProblem<D> p;
  p.frames = net.frame_count();
  p.diagonal.assign(p.frames, IsotropicProblem<D>::Block::Zero());
  p.ats.reserve(net.at_count());
  for (const auto& e : net.ats()) {
    auto kt = kappa_tau(net, e);
    if (!kt) return kt.error();
    IsotropicAt<D> a;
    a.i = e.from;
    a.j = e.to;
    a.T = homogeneous(e.at.mean);
    a.kappa = kt->first;
    a.tau = kt->second;
    p.diagonal[a.j] += a.w().asDiagonal();
    p.diagonal[a.i] += a.weighted() * a.T.transpose();
    p.ats.push_back(a);
  }
  for (const auto& b : p.diagonal)
    p.scale = std::max(p.scale, b.diagonal().template tail<D>().maxCoeff());
  return p;
}

}  // namespace atnet::graph::detail
