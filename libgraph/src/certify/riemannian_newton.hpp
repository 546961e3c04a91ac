// Internal to libgraph: the isotropic problem's Riemannian Newton system on SO(d)ⁿ × ℝ^{dn}
// (certify.cpp's refinement; its tests check it against central differences).
//
// A frame's tangent coordinates ξ = (δt, ω) move it by the retraction t + δt, R Exp(ω); its
// tangent map J takes ξ to vec([δt, R ω^]) (column-major). The gradient's block is
// Jᵀ vec(2 (X M)_i); the Hessian's quadratic form on a tangent vector Ẋ is 2 tr(Ẋ C Ẋᵀ) with
// C = M − Diag(0, Λ), Λ_i = sym(R_iᵀ (X M)_{R_i}) — the Λ term is SO(d)'s curvature against the
// gradient (d²/ds² f(R Exp(sΩ)) = ⟨∇²f RΩ, RΩ⟩ + ⟨∇f, RΩ²⟩) — so its blocks are
// 2 J_aᵀ (C_ab ⊗ I_d) J_b.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "certify/isotropic_problem.hpp"

namespace atnet::graph::detail {

template <int D>
using Rot = Eigen::Matrix<double, D, D>;
template <int D>
constexpr int kRotDof = D == 2 ? 1 : 3;
template <int D>
constexpr int kDof = D + kRotDof<D>;

// The k-th generator of so(d): 2-D [0 −1; 1 0]; 3-D [e_k]×.
template <int D>
Rot<D> generator(int k) {
  Rot<D> g = Rot<D>::Zero();
  if constexpr (D == 2) {
    g(0, 1) = -1.0;
    g(1, 0) = 1.0;
  } else {
    const int a = (k + 1) % 3, b = (k + 2) % 3;
    g(b, a) = 1.0;
    g(a, b) = -1.0;
  }
  return g;
}

template <int D>
Rot<D> rotation_exp(const Eigen::Matrix<double, kRotDof<D>, 1>& w) {
  if constexpr (D == 2) {
    return Eigen::Rotation2Dd(w(0)).toRotationMatrix();
  } else {
    const double a = w.norm();
    if (a == 0.0) return Rot<D>::Identity();
    return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
  }
}

// The tangent map of one frame, ξ = (δt, ω) ↦ vec([δt, R ω^]) (column-major, d(1+d) rows), for
// the retraction t + δt, R Exp(ω).
template <int D>
Eigen::Matrix<double, D*(D + 1), kDof<D>> tangent_map(const Rot<D>& r) {
  Eigen::Matrix<double, D*(D + 1), kDof<D>> j = Eigen::Matrix<double, D*(D + 1), kDof<D>>::Zero();
  for (int a = 0; a < D; ++a) j(a, a) = 1.0;
  for (int k = 0; k < kRotDof<D>; ++k) {
    const Rot<D> g = r * generator<D>(k);
    for (int m = 0; m < D; ++m)
      for (int a = 0; a < D; ++a) j(D * (1 + m) + a, D + k) = g(a, m);
  }
  return j;
}

// C ⊗ I_d: the quadratic form tr(Ẋ_a C Ẋ_bᵀ) on vec(Ẋ).
template <int D>
Eigen::Matrix<double, D*(D + 1), D*(D + 1)> kron_identity(
    const Eigen::Matrix<double, D + 1, D + 1>& c) {
  Eigen::Matrix<double, D*(D + 1), D*(D + 1)> k = Eigen::Matrix<double, D*(D + 1), D*(D + 1)>::Zero();
  for (int a = 0; a <= D; ++a)
    for (int b = 0; b <= D; ++b)
      for (int r = 0; r < D; ++r) k(D * a + r, D * b + r) = c(a, b);
  return k;
}

template <int D>
typename IsotropicProblem<D>::Block rotational_part(const Rot<D>& lambda) {
  typename IsotropicProblem<D>::Block b = IsotropicProblem<D>::Block::Zero();
  b.template bottomRightCorner<D, D>() = lambda;
  return b;
}


// One frame moved by ξ = (δt, ω).
template <int D>
typename IsotropicProblem<D>::X retracted(const typename IsotropicProblem<D>::X& x,
                                          const Eigen::Matrix<double, kDof<D>, 1>& s) {
  typename IsotropicProblem<D>::X out = x;
  out.col(0) += s.template head<D>();
  out.template rightCols<D>() = x.template rightCols<D>() * rotation_exp<D>(s.template tail<kRotDof<D>>());
  return out;
}

// The gradient's and Hessian's blocks at x: one gradient block and one diagonal block per frame,
// one off-diagonal block per AT (row i, column j). `hessian` false: the gradient alone.
template <int D>
struct NewtonSystem {
  std::vector<Eigen::Matrix<double, kDof<D>, 1>> gradient;
  std::vector<Eigen::Matrix<double, kDof<D>, kDof<D>>> diagonal, off;
};

template <int D>
NewtonSystem<D> newton_system(const IsotropicProblem<D>& p,
                              const std::vector<typename IsotropicProblem<D>::X>& x,
                              bool hessian = true) {
  using X = typename IsotropicProblem<D>::X;
  using Block = typename IsotropicProblem<D>::Block;
  using J = Eigen::Matrix<double, D*(D + 1), kDof<D>>;
  const std::vector<X> xm = p.times_m(x);
  std::vector<J> jac(p.frames);
  NewtonSystem<D> out;
  out.gradient.resize(p.frames);
  for (int f = 0; f < p.frames; ++f) {
    jac[f] = tangent_map<D>(x[f].template rightCols<D>());
    const X grad = 2.0 * xm[f];
    out.gradient[f] = jac[f].transpose() * Eigen::Map<const Eigen::Matrix<double, D*(D + 1), 1>>(grad.data());
  }
  if (!hessian) return out;
  out.diagonal.resize(p.frames);
  for (int f = 0; f < p.frames; ++f) {
    // (A named Block, not an expression: Eigen's expressions would keep a reference to the
    // temporary rotational_part.)
    const Block c = p.diagonal[f] - rotational_part<D>(IsotropicProblem<D>::multiplier(x[f], xm[f]));
    out.diagonal[f] = 2.0 * jac[f].transpose() * kron_identity<D>(c) * jac[f];
  }
  out.off.resize(p.ats.size());
  for (std::size_t k = 0; k < p.ats.size(); ++k) {
    const auto& a = p.ats[k];
    const Block mij = -a.weighted();
    out.off[k] = 2.0 * jac[a.i].transpose() * kron_identity<D>(mij) * jac[a.j];
  }
  return out;
}

}  // namespace atnet::graph::detail
