// The Delta-Y transformation of a triangle of ATs (reduce.hpp's delta_y_transform): the merged
// sides' star, and with `consistent` the triangle's own optimum by Gauss-Newton.
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <array>
#include <optional>

#include "atnet/covariance.hpp"
#include "atnet/graph/reduce/reduce.hpp"

namespace atnet::graph {

namespace {

// The triangle's consistent sides (delta_y_transform's `consistent`): Gauss-Newton on the corners
// q and r relative to p from the starts given. Empty where a covariance is singular or the
// iteration does not converge in 50 steps.
template <class Pose>
std::optional<std::array<ApproxTransform<Pose>, 3>> consistent_sides(
    const ApproxTransform<Pose>& A, const ApproxTransform<Pose>& B,
    const ApproxTransform<Pose>& C, Pose xq, Pose xr, int* iterations) {
  constexpr int D = Pose::kDof;
  using Cov = typename Pose::Covariance;
  using Vec = typename Pose::Tangent;
  using Big = Eigen::Matrix<double, 2 * D, 2 * D>;
  using BigVec = Eigen::Matrix<double, 2 * D, 1>;
  std::array<Cov, 3> W;
  for (int k = 0; k < 3; ++k) {
    const Cov& S = (k == 0 ? A : k == 1 ? B : C).cov;
    const Eigen::LLT<Cov> llt(S);
    if (llt.info() != Eigen::Success || !(llt.matrixL().toDenseMatrix().diagonal().array() >
                                          1e-12 * S.diagonal().cwiseSqrt().array())
                                             .all())
      return std::nullopt;
    W[k] = llt.solve(Cov::Identity());
  }
  // J = [[I, 0], [0, I], [Jq, Jr]] over (δq, δr), whose Gauss-Newton matrix is H = Jᵀ W J.
  auto normal_matrix = [&W](const typename Pose::Jacobian& Jq, const typename Pose::Jacobian& Jr) {
    Big H;
    H.template topLeftCorner<D, D>() = W[0] + Jq.transpose() * W[2] * Jq;
    H.template bottomRightCorner<D, D>() = W[1] + Jr.transpose() * W[2] * Jr;
    H.template topRightCorner<D, D>() = Jq.transpose() * W[2] * Jr;
    H.template bottomLeftCorner<D, D>() = H.template topRightCorner<D, D>().transpose();
    return H;
  };
  for (int it = 1; it <= 50; ++it) {
    typename Pose::Jacobian Jq, Jr;
    const Pose qr = between(xq, xr, &Jq, &Jr);
    const Vec ra = minus(xq, A.mean), rb = minus(xr, B.mean), rc = minus(qr, C.mean);
    const Big H = normal_matrix(Jq, Jr);
    BigVec g;  // Jᵀ W r
    g.template head<D>() = W[0] * ra + Jq.transpose() * W[2] * rc;
    g.template tail<D>() = W[1] * rb + Jr.transpose() * W[2] * rc;
    const Eigen::LDLT<Big> ldlt(H);
    if (ldlt.info() != Eigen::Success) return std::nullopt;
    const BigVec step = -ldlt.solve(g);
    if (!step.allFinite()) return std::nullopt;
    xq = plus(xq, Vec(step.template head<D>()));
    xr = plus(xr, Vec(step.template tail<D>()));
    if (step.cwiseAbs().maxCoeff() < 1e-12) {
      // The corners' joint covariance at the optimum, and the sides from it.
      typename Pose::Jacobian Jq2, Jr2;
      const Pose side_c = between(xq, xr, &Jq2, &Jr2);
      const Eigen::LLT<Big> llt(normal_matrix(Jq2, Jr2));
      if (llt.info() != Eigen::Success) return std::nullopt;
      const Big S = llt.solve(Big::Identity());
      Eigen::Matrix<double, D, 2 * D> Jc;
      Jc << Jq2, Jr2;
      *iterations = it;
      return std::array<ApproxTransform<Pose>, 3>{
          ApproxTransform<Pose>{xq, symmetrized(Cov(S.template topLeftCorner<D, D>()))},
          ApproxTransform<Pose>{xr, symmetrized(Cov(S.template bottomRightCorner<D, D>()))},
          ApproxTransform<Pose>{side_c, symmetrized(Cov(Jc * S * Jc.transpose()))}};
    }
  }
  return std::nullopt;
}

}  // namespace

template <class Pose>
Expected<DeltaY<Pose>> delta_y_transform(const ApproxTransform<Pose>& A,
                                         const ApproxTransform<Pose>& B,
                                         const ApproxTransform<Pose>& C, double tol,
                                         bool consistent) {
  auto A1 = merge(A, compound(B, reverse(C)), tol);
  if (!A1) return Error{"A' = A \u2297 (B \u2295 C^R): " + A1.error().message};
  auto B1 = merge(B, compound(A, C), tol);
  if (!B1) return Error{"B' = B \u2297 (A \u2295 C): " + B1.error().message};
  auto C1 = merge(C, compound(reverse(A), B), tol);
  if (!C1) return Error{"C' = C \u2297 (A^R \u2295 B): " + C1.error().message};
  DeltaY<Pose> d;
  d.merged_a = A1.value();
  d.merged_b = B1.value();
  d.merged_c = C1.value();
  if (consistent) {
    if (auto sides = consistent_sides(A, B, C, d.merged_a.mean, d.merged_b.mean, &d.iterations)) {
      d.merged_a = (*sides)[0];
      d.merged_b = (*sides)[1];
      d.merged_c = (*sides)[2];
    }
  }
  // C' expressed in p's frame: rotated by A' (the K of compounding A' ⊕ C').
  typename Pose::Jacobian H, K;
  compose(d.merged_a.mean, d.merged_c.mean, &H, &K);
  using M = typename Pose::Covariance;
  const M Cp = K * d.merged_c.cov * K.transpose();
  auto psd = [&](const M& S) {
    Eigen::SelfAdjointEigenSolver<M> es(symmetrized(S));
    if (es.eigenvalues().minCoeff() >= 0.0) return M(symmetrized(S));
    d.clipped = true;
    return symmetrized(M(es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() *
                         es.eigenvectors().transpose()));
  };
  // The half-sums: the star's arms in series reproduce each merged side.
  d.p_to_x = {Pose(), psd(0.5 * (d.merged_a.cov + d.merged_b.cov - Cp))};
  d.x_to_q = {d.merged_a.mean, psd(0.5 * (d.merged_a.cov + Cp - d.merged_b.cov))};
  d.x_to_r = {d.merged_b.mean, psd(0.5 * (d.merged_b.cov + Cp - d.merged_a.cov))};
  for (const auto* arm : {&d.p_to_x, &d.x_to_q, &d.x_to_r}) {
    if (!is_finite(*arm)) return Error{"the star's covariance overflows (not a finite number)"};
  }
  return d;
}

#define AT_INSTANTIATE(Pose)                                                          \
  template Expected<DeltaY<Pose>> delta_y_transform(const ApproxTransform<Pose>&,     \
                                                    const ApproxTransform<Pose>&,     \
                                                    const ApproxTransform<Pose>&, double, bool);
AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
