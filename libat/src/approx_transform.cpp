#include "at/approx_transform.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <sstream>

#include "at/covariance.hpp"

namespace at {

template <class Pose>
ApproxTransform<Pose> compound(const ApproxTransform<Pose>& a, const ApproxTransform<Pose>& b) {
  typename Pose::Jacobian H, K;
  ApproxTransform<Pose> r;
  r.mean = compose(a.mean, b.mean, &H, &K);
  // Eq. (4).
  r.cov.noalias() = H * a.cov * H.transpose();
  r.cov.noalias() += K * b.cov * K.transpose();
  return r;
}

template <class Pose>
ApproxTransform<Pose> compound(const ApproxTransform<Pose>& a, const ApproxTransform<Pose>& b,
                               const typename Pose::Jacobian& cross_ab) {
  typename Pose::Jacobian H, K;
  ApproxTransform<Pose> r;
  r.mean = compose(a.mean, b.mean, &H, &K);
  const typename Pose::Jacobian HCK = H * cross_ab * K.transpose();
  r.cov = H * a.cov * H.transpose() + K * b.cov * K.transpose() + HCK + HCK.transpose();
  return r;
}

template <class Pose>
ApproxTransform<Pose> compound_chain(std::span<const ApproxTransform<Pose>> chain) {
  ApproxTransform<Pose> r;  // identity, exactly known
  for (const auto& link : chain) r = compound(r, link);
  return r;
}

template <class Pose>
ApproxTransform<Pose> reverse(const ApproxTransform<Pose>& a) {
  typename Pose::Jacobian R;
  ApproxTransform<Pose> r;
  r.mean = inverse(a.mean, &R);
  r.cov.noalias() = R * a.cov * R.transpose();  // Eq. (6)
  return r;
}

template <class Pose>
ApproxTransform<Pose> tail_to_tail(const ApproxTransform<Pose>& a, const ApproxTransform<Pose>& b) {
  return compound(reverse(a), b);
}

template <class Pose>
ApproxTransform<Pose> head_to_head(const ApproxTransform<Pose>& a, const ApproxTransform<Pose>& b) {
  return compound(a, reverse(b));
}

namespace {

template <class V>
std::string format_vector(const V& v) {
  std::ostringstream os;
  os.precision(6);
  os << "(";
  for (int i = 0; i < v.size(); ++i) os << (i ? ", " : "") << v(i);
  os << ")";
  return os.str();
}

}  // namespace

template <class Pose>
Expected<ApproxTransform<Pose>> merge(const ApproxTransform<Pose>& a,
                                      const ApproxTransform<Pose>& b, double exact_tolerance) {
  using M = typename Pose::Jacobian;
  using V = typename Pose::Tangent;
  const M S = a.cov + b.cov;
  const V d = minus(b.mean, a.mean);  // the innovation, angle wrapped
  M Kt;                               // Kᵀ = S⁻¹ C_a (S and C_a symmetric)

  const double scale = S.diagonal().cwiseAbs().maxCoeff();
  Eigen::LLT<M> llt(S);
  bool regular = llt.info() == Eigen::Success && scale > 0.0;
  if (regular) {
    const double min_pivot = llt.matrixLLT().diagonal().cwiseAbs2().minCoeff();
    regular = min_pivot > 1e-12 * scale;
  }
  if (regular) {
    Kt = llt.solve(a.cov);
  } else {
    // Some direction is claimed exactly by both: use the pseudo-inverse on S's range and check
    // that the two means agree along its null space.
    Eigen::SelfAdjointEigenSolver<M> es(S);
    const V lambda = es.eigenvalues();
    const M& U = es.eigenvectors();
    const double lmax = std::max(lambda.maxCoeff(), 0.0);
    V inv = V::Zero();
    for (int i = 0; i < Pose::kDof; ++i) {
      if (lambda(i) > 1e-12 * lmax && lambda(i) > 0.0) {
        inv(i) = 1.0 / lambda(i);
        continue;
      }
      const double gap = U.col(i).dot(d);
      if (std::abs(gap) > exact_tolerance) {
        std::ostringstream os;
        os << "merge: both ATs claim to know the component along " << format_vector(U.col(i))
           << " exactly, but their means differ by " << gap << " in it (tolerance "
           << exact_tolerance << ")";
        return Error{os.str()};
      }
    }
    Kt = U * inv.asDiagonal() * U.transpose() * a.cov;
  }
  ApproxTransform<Pose> r;
  r.mean = plus(a.mean, V(Kt.transpose() * d));  // Eq. (10)
  r.cov = symmetrized(M(a.cov - Kt.transpose() * a.cov));  // Eq. (9)
  return r;
}

template <class Pose>
Expected<ApproxTransform<Pose>> merge_all(std::span<const ApproxTransform<Pose>> ats,
                                          double exact_tolerance) {
  if (ats.empty()) return Error{"merge: no ATs to merge"};
  ApproxTransform<Pose> r = ats.front();
  for (std::size_t i = 1; i < ats.size(); ++i) {
    auto m = merge(r, ats[i], exact_tolerance);
    if (!m) {
      return Error{m.error().message + " (merging AT #" + std::to_string(i + 1) + " of " +
                   std::to_string(ats.size()) + ")"};
    }
    r = std::move(m).value();
  }
  return r;
}

#define AT_INSTANTIATE(Pose)                                                                    \
  template ApproxTransform<Pose> compound(const ApproxTransform<Pose>&,                         \
                                          const ApproxTransform<Pose>&);                        \
  template ApproxTransform<Pose> compound(const ApproxTransform<Pose>&,                         \
                                          const ApproxTransform<Pose>&, const Pose::Jacobian&); \
  template ApproxTransform<Pose> compound_chain(std::span<const ApproxTransform<Pose>>);        \
  template ApproxTransform<Pose> reverse(const ApproxTransform<Pose>&);                         \
  template ApproxTransform<Pose> tail_to_tail(const ApproxTransform<Pose>&,                     \
                                              const ApproxTransform<Pose>&);                    \
  template ApproxTransform<Pose> head_to_head(const ApproxTransform<Pose>&,                     \
                                              const ApproxTransform<Pose>&);                    \
  template Expected<ApproxTransform<Pose>> merge(const ApproxTransform<Pose>&,                  \
                                                 const ApproxTransform<Pose>&, double);         \
  template Expected<ApproxTransform<Pose>> merge_all(std::span<const ApproxTransform<Pose>>,    \
                                                     double);

AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace at
