#include "atnet/approx_transform.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <sstream>

#include "atnet/covariance.hpp"
#include "atnet/so3.hpp"
#include "at_kernels.hpp"

namespace atnet {

namespace {

// C = H A Hᵀ + K B Kᵀ (Eq. 4) with the structure of H and K written out, from the means alone
// (no 6×6 Jacobians are formed): in 2-D H = I + u e₃ᵀ with u = (−(y3−y1), x3−x1, 0) and
// K = diag(R1, 1); in 3-D H = [[I, −D], [0, I]] with D = [t3 − t1]× and K = diag(R1, R1).
// Same result as the dense products of compose()'s Jacobians (a test), a fraction of the work.
Eigen::Matrix3d compound_covariance(const Pose2& a, const Pose2& r, const Eigen::Matrix3d& A,
                                    const Eigen::Matrix3d& B) {
  const double h0 = a.y - r.y, h1 = r.x - a.x;
  const double c = a.cos_theta(), s = a.sin_theta();
  const double a02 = A(0, 2), a12 = A(1, 2), a22 = A(2, 2);
  const double p00 = c * B(0, 0) - s * B(0, 1), p01 = c * B(0, 1) - s * B(1, 1);
  const double p10 = s * B(0, 0) + c * B(0, 1), p11 = s * B(0, 1) + c * B(1, 1);
  Eigen::Matrix3d C;
  C(0, 0) = A(0, 0) + h0 * (2.0 * a02 + h0 * a22) + (p00 * c - p01 * s);
  C(0, 1) = A(0, 1) + h0 * a12 + h1 * a02 + h0 * h1 * a22 + (p00 * s + p01 * c);
  C(1, 1) = A(1, 1) + h1 * (2.0 * a12 + h1 * a22) + (p10 * s + p11 * c);
  C(0, 2) = a02 + h0 * a22 + (c * B(0, 2) - s * B(1, 2));
  C(1, 2) = a12 + h1 * a22 + (s * B(0, 2) + c * B(1, 2));
  C(2, 2) = a22 + B(2, 2);
  C(1, 0) = C(0, 1);
  C(2, 0) = C(0, 2);
  C(2, 1) = C(1, 2);
  return C;
}

Pose3::Covariance compound_covariance(const Pose3& a, const Pose3& r, const Pose3::Covariance& A,
                                      const Pose3::Covariance& B) {
  using M3 = Eigen::Matrix3d;
  const Eigen::Vector3d d = r.t - a.t;
  const M3 R = a.rotation();
  // D X for the skew D = [d]×, column by column: d × x.
  auto skew_times = [&d](const M3& X) {
    M3 Y;
    for (int j = 0; j < 3; ++j) Y.col(j) = d.cross(X.col(j));
    return Y;
  };
  const M3 DA21 = skew_times(A.bottomLeftCorner<3, 3>());
  const M3 DA22 = skew_times(A.bottomRightCorner<3, 3>());
  const M3 DA22D = skew_times(DA22.transpose());  // D A22 Dᵀ = D (D A22)ᵀ
  const M3 RB11 = R * B.topLeftCorner<3, 3>();
  const M3 RB12 = R * B.topRightCorner<3, 3>();
  const M3 RB22 = R * B.bottomRightCorner<3, 3>();
  Pose3::Covariance C;
  C.topLeftCorner<3, 3>().noalias() = RB11 * R.transpose();
  C.topLeftCorner<3, 3>() += A.topLeftCorner<3, 3>() - DA21 - DA21.transpose() + DA22D;
  C.topRightCorner<3, 3>().noalias() = RB12 * R.transpose();
  C.topRightCorner<3, 3>() += A.topRightCorner<3, 3>() - DA22;
  C.bottomRightCorner<3, 3>().noalias() = RB22 * R.transpose();
  C.bottomRightCorner<3, 3>() += A.bottomRightCorner<3, 3>();
  C.bottomLeftCorner<3, 3>() = C.topRightCorner<3, 3>().transpose();
  return C;
}

}  // namespace

template <class Pose>
ApproxTransform<Pose> compound(const ApproxTransform<Pose>& a, const ApproxTransform<Pose>& b) {
  // Built in place: no zero-initialised covariance to overwrite, no copy of the result.
  const Pose mean = compose(a.mean, b.mean);
  return ApproxTransform<Pose>{mean, compound_covariance(a.mean, mean, a.cov, b.cov)};  // Eq. (4)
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

namespace {

// Eq. (6) in 3-D by blocks of the Jacobian −[[A, A T], [0, A]] (A = Rᵀ, T = [t]×): see
// at_kernels.cpp. The covariance is left unset, then written in place by the kernel (a default
// ApproxTransform would be zeroed); with one return of one named result it is built in the
// caller's (in reverse(), under an if constexpr, it was built on the stack and copied).
AT3 reverse3(const AT3& a) {
  const Eigen::Matrix3d R = a.mean.rotation();
  AT3 r{Pose3(), Pose3::Covariance()};
  detail::reverse3_covariance(R.data(), a.mean.t.data(), a.cov.data(), r.cov.data(),
                              r.mean.t.data());
  r.mean.q = a.mean.q.conjugate();  // (a unit quaternion's conjugate needs no normalising)
  return r;
}

}  // namespace

template <class Pose>
ApproxTransform<Pose> reverse(const ApproxTransform<Pose>& a) {
  if constexpr (Pose::kDof == 6) {
    return reverse3(a);
  } else {
    typename Pose::Jacobian R;
    const Pose mean = inverse(a.mean, &R);
    typename Pose::Covariance C;
    C.noalias() = R * a.cov * R.transpose();  // Eq. (6)
    return {mean, C};
  }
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
  const V d = minus(b.mean, a.mean);  // the innovation, angle wrapped

  // Regular unless S is singular after scaling it to a unit diagonal (Jacobi scaling), so that
  // components of very different units or magnitudes (metres of σ 1e3 beside radians of σ 1e-4)
  // are not mistaken for exactly known ones. S = L D Lᵀ (L unit lower triangular, D diagonal)
  // gives the scaled matrix the factor (G L G⁻¹)(G D G)(…)ᵀ with G = diag(S)^(-1/2), so its
  // pivots are D_ii / S_ii: S itself is factored and solved. With W = L⁻¹ C_a and z = L⁻¹ d,
  // the step C_a S⁻¹ d is Wᵀ D⁻¹ z and the merged covariance C_a − C_a S⁻¹ C_a is
  // C_a − Wᵀ D⁻¹ W (half the work of forming the gain): at_kernels.cpp.
  // (The kernel writes the result's covariance in place: no zeros, no copy.)
  V step;
  ApproxTransform<Pose> m{Pose(), M()};
  constexpr auto kernel = Pose::kDof == 3 ? detail::merge_kernel3 : detail::merge_kernel6;
  if (kernel(a.cov.data(), b.cov.data(), d.data(), step.data(), m.cov.data())) {
    m.mean = plus(a.mean, step);  // Eqs. (10) and (9)
    if (!is_finite(m)) return finite_or_error(std::move(m), "merging");
    return m;
  }
  // Some direction is claimed exactly by both: use the pseudo-inverse on S's range and check
  // that the two means agree along its null space.
  const M S = a.cov + b.cov;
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
  const M Kt = U * inv.asDiagonal() * U.transpose() * a.cov;  // Kᵀ = S⁺ C_a
  ApproxTransform<Pose> r;
  r.mean = plus(a.mean, V(Kt.transpose() * d));            // Eq. (10)
  r.cov = symmetrized(M(a.cov - Kt.transpose() * a.cov));  // Eq. (9)
  if (!is_finite(r)) return finite_or_error(std::move(r), "merging");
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

}  // namespace atnet
