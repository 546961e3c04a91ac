/// @file
/// @brief A certificate of global optimality for a solved network, after SE-Sync (Rosen, Carlone,
/// Bandeira, Leonard, IJRR 2019): is this answer the global optimum, or a local minimum?
///
/// The certificate is exact for the *isotropic* problem, in which each AT's information is
/// reduced to one weight κ on its rotation and one weight τ on its translation, as SE-Sync's g2o
/// reader reduces it (2-D: τ = 2 / tr(Iₜ⁻¹), κ = I_θθ; 3-D: τ = 3 / tr(Iₜ⁻¹), κ = 3 / (2 tr(I_R⁻¹)),
/// Iₜ and I_R the translation and rotation blocks of the information over g2o's local error):
///
///     f(t, R) = Σ_ATs κ ‖R_j − R_i R̃‖²_F + τ ‖t_j − t_i − R_i t̃‖²
///
/// The given estimate is first refined to the nearest critical point (t*, R*) of f (Riemannian
/// Newton on SO(d)ⁿ × ℝ^{dn}; a few steps from a solve of the full problem). With X = [t R] and
/// f = tr(X M Xᵀ), the Lagrange multipliers are Λ_i = sym(R_iᵀ (X M)_{R_i}) and the certificate
/// matrix is C = M − Diag(0, Λ_i). S, C's Schur complement over the translations, is SE-Sync's
/// Q − Λ: S ⪰ 0 proves R* globally optimal, and in general f_opt ≥ f(R*) + n·d·min(λ_min(S), 0).
/// λ_min(S) is found by subspace iteration through a block Cholesky of C + σ·Diag(0, I) (which
/// exists exactly when S + σI ≻ 0); certified when that factorisation succeeds at σ = η,
/// η = `tolerance` × the largest rotational diagonal entry of M, which proves λ_min(S) > −η.
/// S's null space at a critical point is known (the rows of R*: S R*ᵀ = 0), and the reported
/// λ_min of a certified estimate is S's eigenvalue there (≈ 0), with the bound n·d·η; where not
/// certified, the shift is bracketed by factorisations and λ_min with its eigenvector (the escape
/// direction) found by subspace iteration deflated of that null space.
///
/// The certificate is of the isotropic problem's optimum reached from the estimate, not of the
/// estimate itself under its full information matrices: `rotation_change` says how far the two
/// are apart, and the costs of both under f are reported.
#pragma once

#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

/// One AT's weights in the isotropic problem.
struct IsotropicWeights {
  double kappa = 0.0;  ///< on its rotation
  double tau = 0.0;    ///< on its translation
};

/// κ and τ of an information matrix over g2o's local error, as SE-Sync's g2o reader reduces it;
/// an Error saying which block (translation or rotation) is not positive definite. Only the
/// blocks are read: the full matrix need not be positive definite.
template <class Pose>
Expected<IsotropicWeights> isotropic_weights(const typename Pose::Covariance& information);

/// The information matrix whose reduction gives back `w`: 2-D diag(τ, τ, κ), 3-D
/// diag(τ I₃, 2κ I₃) (isotropic_weights(isotropic_information(w)) = w).
template <class Pose>
typename Pose::Covariance isotropic_information(const IsotropicWeights& w);

struct CertifyOptions {
  /// η relative to the largest rotational diagonal entry of M (the isotropic problem's scale).
  double tolerance = 1e-10;
  /// Riemannian Newton steps of the refinement to the isotropic problem's critical point.
  int max_iterations = 100;
  /// Threads for the factorisations (0: as many as the machine has).
  int threads = 0;
  /// certified_optimum: the staircase lifts at most this many ranks above d.
  int staircase_ranks = 3;
};

template <class Pose>
struct Certificate {
  bool certified = false;
  /// λ_min(S) at the isotropic critical point (≈ 0 at a certified one: S R*ᵀ = 0).
  double lambda_min = 0.0;
  /// η: the absolute tolerance the certificate used (isotropic cost units).
  double tolerance = 0.0;
  /// f(R*) − f_opt ≤ this (isotropic cost units): f(R*) − tr(Λ) + n·d·η where certified,
  /// f(R*) − tr(Λ) − n·d·λ_min where not (f(R*) − tr(Λ) vanishes at exact optimal translations).
  double suboptimality_bound = 0.0;
  double isotropic_cost = 0.0;           ///< f at the isotropic critical point
  double estimate_isotropic_cost = 0.0;  ///< f at the given estimate
  /// The largest rotation angle between a frame's given pose and its refined one (rad).
  double rotation_change = 0.0;
  /// Relative norm of the Riemannian gradient where the refinement stopped (‖grad f‖ / f).
  double gradient_norm = 0.0;
  int refine_iterations = 0;
  bool refine_converged = false;
  /// certified_optimum: the highest rank the staircase lifted to (0: it was not needed).
  int staircase_rank = 0;
  /// Subspace iterations of the eigenvalue search; factorisations (the refinement's Hessians
  /// and the shifted certificate matrices).
  int eigen_iterations = 0;
  int factorisations = 0;
  double seconds = 0.0;         ///< the whole certificate
  double refine_seconds = 0.0;  ///< of which the refinement
  /// The isotropic critical point, per frame, in the gauge of the given estimate's first
  /// reference frame (which keeps its pose).
  std::vector<Pose> isotropic_poses;
  /// Where not certified: the eigenvector of λ_min(S), one d-vector per frame (the direction
  /// out of the saddle in a lifted rank); empty otherwise.
  std::vector<Eigen::VectorXd> escape_direction;
};

/// Certifies the estimate `poses` (one per frame) of a connected network. `anchor` keeps its
/// pose through the refinement (the isotropic problem is invariant to a global rigid motion).
/// Errors: a network without angular error (its solve is linear: nothing to certify), an AT
/// whose translation or rotation information block is not positive definite (named with its
/// line), a disconnected network, a refinement that breaks down numerically.
template <class Pose>
Expected<Certificate<Pose>> certify(const Network<Pose>& network, const std::vector<Pose>& poses,
                                    FrameId anchor = 0, const CertifyOptions& options = {});

/// The certified optimum of the isotropic problem reached from `poses`: certify(), and where its
/// certificate fails the Riemannian staircase (SE-Sync's): the critical point is lifted to rank
/// d + 1 (each frame's rotation a d-frame in ℝ^{d+1}), where λ_min's eigenvector of S is a
/// direction of negative curvature; f is minimised there (preconditioned Riemannian conjugate
/// gradients, M's factor the preconditioner) and the lifted point certified in turn, up to
/// d + `staircase_ranks`; the lifted optimum is rounded to SO(d)ⁿ (its d leading singular
/// directions, then each block's nearest rotation), refined and certified. The result is that
/// last certificate (isotropic_poses: the optimum, in the gauge of `poses`' anchor;
/// staircase_rank: the rank reached), or the first where it already certifies.
template <class Pose>
Expected<Certificate<Pose>> certified_optimum(const Network<Pose>& network,
                                              const std::vector<Pose>& poses, FrameId anchor = 0,
                                              const CertifyOptions& options = {});

}  // namespace atnet::graph
