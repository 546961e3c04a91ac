#include "atnet/graph/batch/certify.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>

#include "batch/frame_index.hpp"
#include "batch/normal_equations.hpp"
#include "certify/isotropic_problem.hpp"
#include "certify/riemannian_newton.hpp"
#include "factor/fixed_block_cholesky.hpp"

namespace atnet::graph {
namespace {

using detail::IsotropicProblem;
using detail::Rot;
using detail::kDof;
using detail::rotational_part;

template <int D>
struct Refined {
  std::vector<typename IsotropicProblem<D>::X> x;
  int iterations = 0;
  int factorisations = 0;
  bool converged = false;
  double gradient_norm = 0.0;
};

// Riemannian Newton (damped where the Hessian is not positive definite or a step does not
// decrease f) on SO(d)ⁿ × ℝ^{dn} with frame `anchor` held. The Riemannian Hessian's quadratic
// form on a tangent vector Ẋ is 2 tr(Ẋ C Ẋᵀ), C = M − Diag(0, Λ) (the Λ term is the curvature of
// SO(d) against the gradient), so its blocks are 2 J_aᵀ (C_ab ⊗ I) J_b.
template <class Pose>
Expected<Refined<detail::dimension_of<Pose>()>> refine(
    const Network<Pose>& net, const IsotropicProblem<detail::dimension_of<Pose>()>& p,
    std::vector<typename IsotropicProblem<detail::dimension_of<Pose>()>::X> x, FrameId anchor,
    const CertifyOptions& o) {
  constexpr int D = detail::dimension_of<Pose>(), B = kDof<D>;
  using X = typename IsotropicProblem<D>::X;
  const detail::Index ix = detail::index_frames(p.frames, {anchor});
  FixedBlockCholesky<B> h(B, ix.free, detail::block_pairs(net, ix));
  h.set_threads(detail::factor_threads(o.threads));
  std::vector<typename FixedBlockCholesky<B>::Slot> slot_ii(ix.free), slot_ij(p.ats.size());
  for (int f = 0; f < p.frames; ++f)
    if (ix.block[f] >= 0) slot_ii[ix.block[f]] = h.slot(ix.block[f], ix.block[f]);
  for (std::size_t k = 0; k < p.ats.size(); ++k) {
    const int a = ix.block[p.ats[k].i], b = ix.block[p.ats[k].j];
    if (a >= 0 && b >= 0) slot_ij[k] = h.slot(a, b);
  }
  Refined<D> out;
  double f = p.cost(x);
  double mu = 0.0;
  // Below this, f is rounding (a consistent network's optimum is 0).
  const double floor = 1e-24 * p.scale * p.frames;
  Eigen::VectorXd g(B * ix.free);
  // Near the critical point the Hessian hardly changes: its factor is kept (steps cost a solve)
  // while each step shrinks the decrement tenfold, and made anew when one does not.
  bool frozen = false;
  double last_decrement = std::numeric_limits<double>::infinity();
  for (int it = 0; it < o.max_iterations; ++it) {
    const detail::NewtonSystem<D> sys = detail::newton_system<D>(p, x, !frozen);
    for (int fr = 0; fr < p.frames; ++fr)
      if (ix.block[fr] >= 0) g.segment<B>(B * ix.block[fr]) = sys.gradient[fr];
    out.gradient_norm = g.norm() / std::max(f, floor);
    if (!frozen) {
      h.set_zero();
      for (int fr = 0; fr < p.frames; ++fr)
        if (ix.block[fr] >= 0) h.add(slot_ii[ix.block[fr]], sys.diagonal[fr]);
      for (std::size_t k = 0; k < p.ats.size(); ++k)
        if (ix.block[p.ats[k].i] >= 0 && ix.block[p.ats[k].j] >= 0) h.add(slot_ij[k], sys.off[k]);
      if (mu > 0.0)
        for (int k = 0; k < B * ix.free; ++k) h.add_diagonal(k, mu);
      ++out.factorisations;
      if (!h.factorize()) {
        mu = std::max(10.0 * mu, 1e-9 * p.scale);
        ++out.iterations;
        continue;
      }
    }
    const Eigen::VectorXd step = -h.solve(g);
    if (!step.allFinite()) return Error{"the isotropic refinement's Newton step is not finite"};
    const double decrement = -g.dot(step);  // > 0 for a positive definite (damped) Hessian
    // The kept factor has reached rounding where it stops contracting below the decrement a
    // fresh one stops at; above that it is made anew.
    const bool stalled = frozen && !(decrement <= 0.1 * last_decrement);
    if (stalled && !(decrement <= 1e-13 * f + floor)) {
      frozen = false;
      continue;
    }
    last_decrement = decrement;
    ++out.iterations;
    auto moved = [&](double along) {
      std::vector<X> next = x;
      for (int fr = 0; fr < p.frames; ++fr)
        if (ix.block[fr] >= 0) next[fr] = detail::retracted<D>(x[fr], along * step.segment<B>(B * ix.block[fr]));
      return next;
    };
    if ((stalled || decrement <= (frozen ? 1e-16 : 1e-13) * f + floor) && mu == 0.0) {
      // A small pure Newton step is taken even where f rises by rounding: it still halves the
      // digits of the gradient, on which λ_min's digits rest.
      x = moved(1.0);
      out.converged = true;
      break;
    }
    // Backtracking along the step (Armijo): a flat valley of f, where the quadratic model
    // holds only for a part of the step, is crossed without damping the Hessian.
    bool accepted = false;
    for (double along = 1.0; along > 1e-6; along *= 0.5) {
      std::vector<X> next = moved(along);
      const double fn = p.cost(next);
      if (fn <= f - 1e-4 * along * decrement) {
        x = std::move(next);
        f = fn;
        accepted = true;
        break;
      }
    }
    if (accepted) {
      mu = mu > 1e-8 * p.scale ? mu / 10.0 : 0.0;
      frozen = mu == 0.0 && decrement <= 1e-4 * f;
    } else {
      frozen = false;
      mu = std::max(10.0 * mu, 1e-9 * p.scale);
    }
  }
  out.x = std::move(x);
  return out;
}

// The subspace iteration on (S + σI)⁻¹ through a factor of C + σ·Diag(0, I) (+ w at the
// anchor's translation, which removes the translations' common shift without changing S).
template <int D>
class ShiftedInverse {
 public:
  static constexpr int B = D + 1;
  ShiftedInverse(const IsotropicProblem<D>& p, const std::vector<std::pair<int, int>>& pairs,
                 const std::vector<typename IsotropicProblem<D>::Block>& c_diag, FrameId anchor,
                 int threads)
      : p_(p), c_diag_(c_diag), anchor_(anchor), chol_(B, p.frames, pairs) {
    chol_.set_threads(threads);
    for (int f = 0; f < p.frames; ++f) diag_slot_.push_back(chol_.slot(f, f));
    for (const auto& a : p.ats) off_slot_.push_back(chol_.slot(a.i, a.j));
  }
  // Factors C + σ·Diag(0, I); false where it is not positive definite (λ_min(S) ≤ −σ).
  bool factor(double sigma) {
    chol_.set_zero();
    for (int f = 0; f < p_.frames; ++f) {
      typename IsotropicProblem<D>::Block c = c_diag_[f];
      c.template bottomRightCorner<D, D>().diagonal().array() += sigma;
      if (f == anchor_) c(0, 0) += std::max(p_.scale, 1.0);
      chol_.add(diag_slot_[f], c);
    }
    for (std::size_t k = 0; k < p_.ats.size(); ++k)
      chol_.add(off_slot_[k], (-p_.ats[k].weighted()).eval());
    sigma_ = sigma;
    ++factorisations_;
    return static_cast<bool>(chol_.factorize());
  }
  double sigma() const { return sigma_; }
  int factorisations() const { return factorisations_; }
  // The solution y of (C + σ·Diag(0, I)) y = [0; v] for v of d·n rows (frame-major, d per
  // frame): its rotational rows are (S + σI)⁻¹ v, its translational ones minimise the form of C.
  Eigen::MatrixXd solve(const Eigen::MatrixXd& v) const {
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(B * p_.frames, v.cols());
    for (int f = 0; f < p_.frames; ++f) rhs.middleRows(B * f + 1, D) = v.middleRows(D * f, D);
    return chol_.solve(rhs);
  }
  Eigen::MatrixXd rotational(const Eigen::MatrixXd& y) const {
    Eigen::MatrixXd out(D * p_.frames, y.cols());
    for (int f = 0; f < p_.frames; ++f) out.middleRows(D * f, D) = y.middleRows(B * f + 1, D);
    return out;
  }
  // (S + σI)⁻¹ V.
  Eigen::MatrixXd apply(const Eigen::MatrixXd& v) const { return rotational(solve(v)); }
  // yᵀ C y for one column y (no shift, no anchor): at y = solve(v) it is wᵀ S w, w the
  // rotational rows, with an error of second order in the translations' (they minimise it).
  double form(const Eigen::VectorXd& y) const {
    double q = 0.0;
    for (int f = 0; f < p_.frames; ++f) {
      const auto yf = y.segment<B>(B * f);
      q += yf.dot(c_diag_[f] * yf);
    }
    for (const auto& a : p_.ats) q -= 2.0 * y.segment<B>(B * a.i).dot(a.weighted() * y.segment<B>(B * a.j));
    return q;
  }

 private:
  const IsotropicProblem<D>& p_;
  const std::vector<typename IsotropicProblem<D>::Block>& c_diag_;
  FrameId anchor_;
  FixedBlockCholesky<B> chol_;
  std::vector<typename FixedBlockCholesky<B>::Slot> diag_slot_, off_slot_;
  double sigma_ = 0.0;
  int factorisations_ = 0;
};

struct Eigenpair {
  double value = 0.0;
  Eigen::VectorXd vector;
  bool converged = false;
  int iterations = 0;
};

// The Rayleigh quotient of S at (S + σI)⁻¹ u (computed as the form of C at the solve, not as
// 1/θ − σ, which loses the digits of σ), and that vector normalised.
template <int D>
Eigenpair rayleigh(const ShiftedInverse<D>& op, const Eigen::VectorXd& u) {
  const Eigen::VectorXd y = op.solve(u);
  const Eigen::VectorXd w = op.rotational(y);
  return {op.form(y) / w.squaredNorm(), w.normalized(), true};
}

// The smallest eigenvalue of S. S's null space at a critical point is known: the rows of R*
// (`null`, orthonormal columns), whose smallest Rayleigh quotient (≈ 0) is `in_null`. The rest of
// the spectrum is searched by subspace iteration with Rayleigh–Ritz on (S + σI)⁻¹ deflated of
// `null` — without the deflation an exact null vector, converged from the start, would end the
// iteration before a negative eigenvalue had grown out of the random vectors.
template <int D>
Eigenpair smallest_eigenpair(const ShiftedInverse<D>& op, const Eigen::MatrixXd& null,
                             const Eigenpair& in_null) {
  const int n = static_cast<int>(null.rows());
  const int p = 3;
  const Eigenpair& best = in_null;
  auto deflate = [&](Eigen::MatrixXd m) {
    m -= null * (null.transpose() * m);
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(m);
    return Eigen::MatrixXd(qr.householderQ() * Eigen::MatrixXd::Identity(n, m.cols()));
  };
  std::mt19937 rng(20190101u);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd v(n, p);
  for (int c = 0; c < p; ++c)
    for (int r = 0; r < n; ++r) v(r, c) = normal(rng);
  v = deflate(v);
  Eigen::VectorXd u;
  bool converged = false;
  int it = 0;
  for (; it < 500 && !converged; ++it) {
    Eigen::MatrixXd w = op.apply(v);
    w -= null * (null.transpose() * w);
    const Eigen::MatrixXd hm = v.transpose() * w;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (hm + hm.transpose()));
    const double theta = es.eigenvalues()(p - 1);  // the largest θ: the smallest λ = 1/θ − σ
    const Eigen::VectorXd y = es.eigenvectors().col(p - 1);
    u = v * y;
    converged = it >= 2 && (w * y - theta * u).norm() <= 1e-10 * std::abs(theta);
    v = deflate(w);
  }
  Eigenpair rest = rayleigh(op, u);
  rest.converged = converged;
  rest.iterations = it;
  if (rest.value < best.value) return rest;
  Eigenpair out = best;
  out.converged = converged;
  out.iterations = it;
  return out;
}

template <class Pose>
Pose pose_of(const Eigen::Matrix<double, detail::dimension_of<Pose>(),
                                  detail::dimension_of<Pose>() + 1>& x) {
  if constexpr (detail::dimension_of<Pose>() == 2) {
    return Pose2(x(0, 0), x(1, 0), std::atan2(x(1, 1), x(0, 1)));
  } else {
    return Pose3(x.col(0), Eigen::Quaterniond(Eigen::Matrix3d(x.template rightCols<3>())));
  }
}

template <int D>
double rotation_angle(const Rot<D>& a, const Rot<D>& b) {
  const Rot<D> r = a.transpose() * b;
  if constexpr (D == 2) {
    return std::abs(std::atan2(r(1, 0), r(0, 0)));
  } else {
    return Eigen::AngleAxisd(r).angle();
  }
}

// A frame's block of a point of any rank r ≥ d: [t Y], r × (1 + d).
template <int D>
using Lifted = Eigen::Matrix<double, Eigen::Dynamic, D + 1>;

// The certificate at a point of any rank (d, or r > d on the staircase): C = M − Diag(0, Λ),
// its factor at σ = η, and where that fails the bracketed shift, λ_min and its eigenvector.
template <int D>
struct Test {
  bool certified = false;
  double lambda_min = 0.0;
  double lower = 0.0;         // the lower bound on λ_min(S) the suboptimality bound rests on
  double trace_lambda = 0.0;  // tr(Λ): f at the point less its translations' gradient term
  int eigen_iterations = 0, factorisations = 0;
  Eigen::VectorXd vector;  // not certified: λ_min's eigenvector, d per frame
  Eigen::VectorXd full;    // ... with its translations, 1 + d per frame (t, then rotation)
};

template <int D>
Expected<Test<D>> test_at(const IsotropicProblem<D>& p, const std::vector<Lifted<D>>& y,
                          FrameId anchor, double eta, int threads) {
  using Block = typename IsotropicProblem<D>::Block;
  const std::vector<Lifted<D>> ym = p.times_m(y);
  std::vector<Block> c_diag(p.frames);
  Test<D> t;
  double lambda_top = 0.0;  // S ⪰ −max λ(Λ_i) I, since M ⪰ 0
  for (int f = 0; f < p.frames; ++f) {
    const Rot<D> lam = IsotropicProblem<D>::multiplier(y[f], ym[f]);
    t.trace_lambda += lam.trace();
    c_diag[f] = p.diagonal[f] - rotational_part<D>(lam);
    lambda_top = std::max(lambda_top, Eigen::SelfAdjointEigenSolver<Rot<D>>(lam).eigenvalues().maxCoeff());
  }
  std::vector<std::pair<int, int>> pairs;
  pairs.reserve(p.ats.size());
  for (const auto& a : p.ats) pairs.push_back({a.i, a.j});
  ShiftedInverse<D> op(p, pairs, c_diag, anchor, threads);
  t.certified = op.factor(eta);
  if (!t.certified) {
    // λ_min(S) ≤ −η: bracket it between a shift that fails and one that factors.
    double lo = eta, hi = eta;
    do {
      lo = hi;
      hi *= 10.0;
    } while (hi < 10.0 * (lambda_top + eta) && !op.factor(hi));
    if (op.sigma() != hi && !op.factor(hi)) {
      return Error{"the certificate matrix could not be shifted positive definite"};
    }
    for (int k = 0; k < 6; ++k) {  // bisect to within 1.1× of |λ_min|: a fast subspace iteration
      const double mid = std::sqrt(lo * hi);
      if (hi / lo < 1.1) break;
      if (op.factor(mid)) {
        hi = mid;
      } else {
        lo = mid;
      }
    }
    if (op.sigma() != hi) op.factor(hi);
  }
  // S's null space: the rows of Y (of R* at rank d). On it S's form is Y C Yᵀ / n (the
  // translations are optimal for the rotations), summed from (Y C)_i, the gradient's blocks:
  // small terms, not the large ones of C whose sum cancels.
  const int r = static_cast<int>(y[0].rows());
  Eigen::MatrixXd rows(D * p.frames, r);
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(r, r);
  for (int f = 0; f < p.frames; ++f) {
    rows.middleRows(D * f, D) = y[f].template rightCols<D>().transpose();
    Lifted<D> yc = ym[f];
    yc.template rightCols<D>() -= y[f].template rightCols<D>() * IsotropicProblem<D>::multiplier(y[f], ym[f]);
    g += yc * y[f].transpose();
  }
  // An orthonormal basis of the rows' span (a lifted point may have fewer than r independent).
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(rows, Eigen::ComputeThinU | Eigen::ComputeThinV);
  int rank = 0;
  while (rank < r && svd.singularValues()(rank) > 1e-8 * svd.singularValues()(0)) ++rank;
  const Eigen::MatrixXd null = svd.matrixU().leftCols(rank);
  // The form on the basis: null = rows V Σ⁻¹, so nullᵀ S null = Σ⁻¹ Vᵀ (rowsᵀ S rows) V Σ⁻¹.
  const Eigen::MatrixXd vs = svd.matrixV().leftCols(rank) *
                             svd.singularValues().head(rank).cwiseInverse().asDiagonal();
  const Eigen::MatrixXd gn = vs.transpose() * (0.5 * (g + g.transpose())) * vs;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> gs(gn);
  const Eigenpair in_null{gs.eigenvalues()(0), null * gs.eigenvectors().col(0), true};
  if (t.certified) {
    // S + ηI ≻ 0 is proven by the factorisation, so λ_min(S) ∈ (−η, λ_null]: the null space's
    // eigenvalue is reported, and the bound rests on the proven −η.
    t.lambda_min = in_null.value;
    t.lower = -eta;
  } else {
    const Eigenpair e = smallest_eigenpair<D>(op, null, in_null);
    t.lambda_min = e.value;
    t.eigen_iterations = e.iterations;
    // λ_min(S) > −σ where C + σ·Diag(0, I) factored: the bound rests on that where the
    // iteration did not converge.
    t.lower = e.converged ? std::min(e.value, 0.0) : -op.sigma();
    t.vector = e.vector;
    const Eigen::VectorXd full = op.solve(e.vector);  // the translations that go with it
    t.full = full / op.rotational(full).norm();
  }
  t.factorisations = op.factorisations();
  return t;
}

template <int D>
std::vector<Lifted<D>> lifted(const std::vector<typename IsotropicProblem<D>::X>& x) {
  return {x.begin(), x.end()};
}

// The staircase's lifted problem: f on St(d, r)ⁿ × ℝ^{r×n} (each frame's rotation block r × d
// with orthonormal columns), minimised by preconditioned Riemannian conjugate gradients.
template <int D>
Lifted<D> tangent(const Lifted<D>& y, const Lifted<D>& g) {  // projection onto y's tangent space
  Lifted<D> out = g;
  const auto yr = y.template rightCols<D>();
  const Rot<D> a = yr.transpose() * g.template rightCols<D>();
  out.template rightCols<D>() -= yr * (0.5 * (a + a.transpose()));
  return out;
}

template <int D>
Lifted<D> retract(const Lifted<D>& y, const Lifted<D>& xi) {  // + ξ, then the polar factor
  Lifted<D> out = y + xi;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(out.template rightCols<D>(),
                                        Eigen::ComputeThinU | Eigen::ComputeThinV);
  out.template rightCols<D>() = svd.matrixU() * svd.matrixV().transpose();
  return out;
}

template <int D>
double inner(const std::vector<Lifted<D>>& a, const std::vector<Lifted<D>>& b) {
  double s = 0.0;
  for (std::size_t f = 0; f < a.size(); ++f) s += a[f].cwiseProduct(b[f]).sum();
  return s;
}

// Preconditioned Riemannian CG (Polak–Ribière+, Armijo backtracking) at the rank of `y`; the
// preconditioner is M's factor (with the anchor's translation weighted), applied to each row.
template <int D>
std::vector<Lifted<D>> minimise_lifted(const IsotropicProblem<D>& p, std::vector<Lifted<D>> y,
                                       FrameId anchor, int threads, int max_iterations) {
  constexpr int B = D + 1;
  const int n = p.frames, r = static_cast<int>(y[0].rows());
  std::vector<std::pair<int, int>> pairs;
  for (const auto& a : p.ats) pairs.push_back({a.i, a.j});
  FixedBlockCholesky<B> m(B, n, pairs);
  m.set_threads(threads);
  m.set_zero();
  for (int f = 0; f < n; ++f) {
    typename IsotropicProblem<D>::Block c = p.diagonal[f];
    c.diagonal().array() += 1e-9 * p.scale;
    if (f == anchor) c(0, 0) += std::max(p.scale, 1.0);
    m.add(m.slot(f, f), c);
  }
  for (const auto& a : p.ats) m.add(m.slot(a.i, a.j), (-a.weighted()).eval());
  if (!m.factorize()) return y;
  auto riemannian = [&](const std::vector<Lifted<D>>& at) {
    std::vector<Lifted<D>> g = p.times_m(at);
    for (int f = 0; f < n; ++f) g[f] = tangent<D>(at[f], 2.0 * g[f]);
    return g;
  };
  auto precondition = [&](const std::vector<Lifted<D>>& at, const std::vector<Lifted<D>>& g) {
    Eigen::MatrixXd rhs(B * n, r);
    for (int f = 0; f < n; ++f) rhs.middleRows(B * f, B) = g[f].transpose();
    const Eigen::MatrixXd z = m.solve(rhs);
    std::vector<Lifted<D>> out(n);
    for (int f = 0; f < n; ++f) out[f] = tangent<D>(at[f], z.middleRows(B * f, B).transpose());
    return out;
  };
  auto moved = [&](const std::vector<Lifted<D>>& at, const std::vector<Lifted<D>>& d, double t) {
    std::vector<Lifted<D>> out(n);
    for (int f = 0; f < n; ++f) out[f] = retract<D>(at[f], t * d[f]);
    return out;
  };
  double f = p.cost(y);
  std::vector<Lifted<D>> g = riemannian(y), z = precondition(y, g), d(n);
  for (int k = 0; k < n; ++k) d[k] = -z[k];
  double gz = inner<D>(g, z), step = 1.0;
  for (int it = 0; it < max_iterations; ++it) {
    double slope = inner<D>(g, d);
    if (!(slope < 0.0)) {
      for (int k = 0; k < n; ++k) d[k] = -z[k];
      slope = -gz;
    }
    double t = std::min(1.0, 2.0 * step);
    std::vector<Lifted<D>> next;
    double fn = f;
    for (; t > 1e-12; t *= 0.5) {
      next = moved(y, d, t);
      fn = p.cost(next);
      if (fn <= f + 1e-4 * t * slope) break;
    }
    if (!(t > 1e-12)) break;
    step = t;
    const bool done = f - fn <= 1e-13 * f;
    y = std::move(next);
    f = fn;
    if (done) break;
    std::vector<Lifted<D>> gn = riemannian(y), zn = precondition(y, gn);
    double num = 0.0;
    for (int k = 0; k < n; ++k) num += gn[k].cwiseProduct(zn[k] - tangent<D>(y[k], z[k])).sum();
    const double beta = std::max(0.0, num / gz);
    for (int k = 0; k < n; ++k) d[k] = -zn[k] + beta * tangent<D>(y[k], d[k]);
    g = std::move(gn);
    z = std::move(zn);
    gz = inner<D>(g, z);
    if (!(gz > 0.0)) break;
  }
  return y;
}

// Rounds a lifted point to rank d: its rotation rows projected on their d leading left singular
// vectors, reflected where most blocks would have det < 0, each block then its nearest rotation.
template <int D>
std::vector<typename IsotropicProblem<D>::X> rounded(const std::vector<Lifted<D>>& y) {
  const int n = static_cast<int>(y.size()), r = static_cast<int>(y[0].rows());
  Eigen::MatrixXd rows(r, D * n);
  for (int f = 0; f < n; ++f) rows.middleCols(D * f, D) = y[f].template rightCols<D>();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(rows, Eigen::ComputeThinU);
  Eigen::MatrixXd pd = svd.matrixU().leftCols(D).transpose();
  int negative = 0;
  for (int f = 0; f < n; ++f) negative += (pd * y[f].template rightCols<D>()).determinant() < 0.0;
  if (2 * negative > n) pd.row(0) *= -1.0;
  std::vector<typename IsotropicProblem<D>::X> out(n);
  for (int f = 0; f < n; ++f) {
    out[f] = pd * y[f];
    Eigen::JacobiSVD<Rot<D>> s(out[f].template rightCols<D>(), Eigen::ComputeFullU | Eigen::ComputeFullV);
    Rot<D> u = s.matrixU();
    if ((u * s.matrixV().transpose()).determinant() < 0.0) u.col(D - 1) *= -1.0;
    out[f].template rightCols<D>() = u * s.matrixV().transpose();
  }
  return out;
}

// The Riemannian staircase from a rank-d critical point whose certificate failed (`t`): lift by
// one rank, step along λ_min's eigenvector (a direction of negative curvature in the lifted
// space, where the point is a saddle), minimise there, and test the certificate of the lifted
// point; up to `max_rank`. Returns the lifted optimum and the rank reached.
template <int D>
std::pair<std::vector<Lifted<D>>, int> staircase(const IsotropicProblem<D>& p,
                                                 std::vector<Lifted<D>> y, Test<D> t,
                                                 FrameId anchor, double eta, int threads,
                                                 int max_rank) {
  int r = static_cast<int>(y[0].rows());
  while (!t.certified && r < max_rank && t.full.size() > 0) {
    ++r;
    std::vector<Lifted<D>> dir(p.frames);
    for (int f = 0; f < p.frames; ++f) {
      y[f].conservativeResize(r, Eigen::NoChange);
      y[f].row(r - 1).setZero();
      dir[f] = Lifted<D>::Zero(r, D + 1);
      dir[f].row(r - 1) = t.full.template segment<D + 1>((D + 1) * f).transpose();
    }
    const double f0 = p.cost(y);
    double alpha = 1.0 / std::max(1e-300, t.full.cwiseAbs().maxCoeff());
    std::vector<Lifted<D>> next(p.frames);
    bool descended = false;
    for (int k = 0; k < 60 && !descended; ++k, alpha *= 0.5) {
      for (int f = 0; f < p.frames; ++f) next[f] = retract<D>(y[f], alpha * dir[f]);
      descended = p.cost(next) < f0;
    }
    if (!descended) break;
    y = minimise_lifted<D>(p, std::move(next), anchor, threads, 2000);
    auto tested = test_at<D>(p, y, anchor, eta, threads);
    if (!tested) break;
    t = std::move(tested).value();
  }
  return {std::move(y), r};
}

}  // namespace

template <class Pose>
Expected<IsotropicWeights> isotropic_weights(const typename Pose::Covariance& information) {
  constexpr int D = detail::dimension_of<Pose>(), R = Pose::kDof - D;
  const Eigen::Matrix<double, D, D> it = information.template topLeftCorner<D, D>();
  const Eigen::Matrix<double, R, R> ir = information.template bottomRightCorner<R, R>();
  Eigen::LLT<Eigen::Matrix<double, D, D>> lt(it);
  Eigen::LLT<Eigen::Matrix<double, R, R>> lr(ir);
  if (!it.allFinite() || lt.info() != Eigen::Success) {
    return Error{"its translation information block is not positive definite, so it has no "
                 "isotropic weight tau"};
  }
  if (!ir.allFinite() || lr.info() != Eigen::Success) {
    return Error{"its rotation information block is not positive definite, so it has no "
                 "isotropic weight kappa"};
  }
  IsotropicWeights w;
  w.tau = D / lt.solve(Eigen::Matrix<double, D, D>::Identity()).trace();
  if constexpr (D == 2) {
    w.kappa = ir(0, 0);
  } else {
    w.kappa = 3.0 / (2.0 * lr.solve(Eigen::Matrix<double, R, R>::Identity()).trace());
  }
  if (!(w.tau > 0.0 && w.kappa > 0.0 && std::isfinite(w.tau) && std::isfinite(w.kappa))) {
    return Error{"its isotropic weights are not finite and positive"};
  }
  return w;
}

template <class Pose>
typename Pose::Covariance isotropic_information(const IsotropicWeights& w) {
  constexpr int D = detail::dimension_of<Pose>();
  typename Pose::Covariance info = Pose::Covariance::Zero();
  info.template topLeftCorner<D, D>().diagonal().setConstant(w.tau);
  info.template bottomRightCorner<Pose::kDof - D, Pose::kDof - D>().diagonal().setConstant(
      D == 2 ? w.kappa : 2.0 * w.kappa);
  return info;
}

template Expected<IsotropicWeights> isotropic_weights<Pose2>(const Pose2::Covariance&);
template Expected<IsotropicWeights> isotropic_weights<Pose3>(const Pose3::Covariance&);
template Pose2::Covariance isotropic_information<Pose2>(const IsotropicWeights&);
template Pose3::Covariance isotropic_information<Pose3>(const IsotropicWeights&);

template <class Pose>
Expected<Certificate<Pose>> certify(const Network<Pose>& net, const std::vector<Pose>& poses,
                                    FrameId anchor, const CertifyOptions& o) {
  constexpr int D = detail::dimension_of<Pose>();
  using X = typename IsotropicProblem<D>::X;
  const auto t0 = std::chrono::steady_clock::now();
  if (net.frame_count() == 0 || net.at_count() == 0) return Error{"the network is empty"};
  if (static_cast<int>(poses.size()) != net.frame_count()) {
    return Error{"the estimate has " + std::to_string(poses.size()) + " poses for a network of " +
                 std::to_string(net.frame_count()) + " frames"};
  }
  if (anchor < 0 || anchor >= net.frame_count()) return Error{"the anchor frame is out of range"};
  if (!(o.tolerance > 0.0 && o.tolerance < 1.0)) return Error{"tolerance must be in (0, 1)"};
  if (o.max_iterations < 1) return Error{"max_iterations must be at least 1"};
  if (Status s = detail::check_connected(net, {anchor}); !s) return Error{s.message()};
  bool angular = false;
  for (const auto& e : net.ats()) angular = angular || !detail::edge_weight(e).rotation_exact;
  if (!angular) {
    return Error{"the network has no angular error: its solve is linear, so its answer is the "
                 "global optimum and there is nothing to certify"};
  }
  auto problem = detail::isotropic_problem(net);
  if (!problem) return problem.error();
  const IsotropicProblem<D>& p = problem.value();

  std::vector<X> x(p.frames);
  for (int f = 0; f < p.frames; ++f) {
    x[f].col(0) = poses[f].translation();
    x[f].template rightCols<D>() = poses[f].rotation();
  }
  Certificate<Pose> cert;
  cert.estimate_isotropic_cost = p.cost(x);
  auto refined = refine(net, p, x, anchor, o);
  if (!refined) return refined.error();
  const std::vector<X>& xs = refined->x;
  cert.refine_iterations = refined->iterations;
  cert.refine_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  cert.refine_converged = refined->converged;
  cert.gradient_norm = refined->gradient_norm;
  cert.isotropic_cost = p.cost(xs);
  for (int f = 0; f < p.frames; ++f) {
    cert.rotation_change =
        std::max(cert.rotation_change,
                 rotation_angle<D>(x[f].template rightCols<D>(), xs[f].template rightCols<D>()));
    cert.isotropic_poses.push_back(pose_of<Pose>(xs[f]));
  }

  const double eta = o.tolerance * p.scale;
  cert.tolerance = eta;
  auto t = test_at<D>(p, lifted<D>(xs), anchor, eta, detail::factor_threads(o.threads));
  if (!t) return t.error();
  cert.certified = t->certified;
  cert.lambda_min = t->lambda_min;
  cert.eigen_iterations = t->eigen_iterations;
  for (int f = 0; f < p.frames && !t->certified; ++f)
    cert.escape_direction.push_back(t->vector.template segment<D>(D * f));
  // For every feasible X, f(X) = tr(X C Xᵀ) + tr(Λ) ≥ n·d·λ_min(S) + tr(Λ).
  cert.suboptimality_bound = std::max(
      0.0, cert.isotropic_cost - t->trace_lambda - static_cast<double>(p.frames) * D * t->lower);
  cert.factorisations = refined->factorisations + t->factorisations;
  cert.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return cert;
}

template <class Pose>
Expected<Certificate<Pose>> certified_optimum(const Network<Pose>& net,
                                              const std::vector<Pose>& poses, FrameId anchor,
                                              const CertifyOptions& o) {
  constexpr int D = detail::dimension_of<Pose>();
  using X = typename IsotropicProblem<D>::X;
  const auto t0 = std::chrono::steady_clock::now();
  auto first = certify(net, poses, anchor, o);
  if (!first || first->certified) return first;
  auto problem = detail::isotropic_problem(net);
  if (!problem) return problem.error();
  const IsotropicProblem<D>& p = problem.value();
  std::vector<X> xs(p.frames);
  for (int f = 0; f < p.frames; ++f) {
    xs[f].col(0) = first->isotropic_poses[f].translation();
    xs[f].template rightCols<D>() = first->isotropic_poses[f].rotation();
  }
  const int threads = detail::factor_threads(o.threads);
  auto t = test_at<D>(p, lifted<D>(xs), anchor, first->tolerance, threads);
  if (!t) return t.error();
  auto [y, rank] = staircase<D>(p, lifted<D>(xs), std::move(t).value(), anchor,
                                first->tolerance, threads, D + o.staircase_ranks);
  const std::vector<X> xr = rounded<D>(y);
  // The rounded point in the given estimate's gauge: the anchor keeps its pose.
  const Pose a = pose_of<Pose>(xr[anchor]);
  std::vector<Pose> start(p.frames);
  for (int f = 0; f < p.frames; ++f) start[f] = compose(poses[anchor], between(a, pose_of<Pose>(xr[f])));
  auto final = certify(net, start, anchor, o);
  if (!final) return final;
  final->staircase_rank = rank;
  final->estimate_isotropic_cost = first->estimate_isotropic_cost;
  final->rotation_change = 0.0;
  for (int f = 0; f < p.frames; ++f) {
    final->rotation_change = std::max(
        final->rotation_change,
        rotation_angle<D>(poses[f].rotation(), final->isotropic_poses[f].rotation()));
  }
  final->refine_iterations += first->refine_iterations;
  final->factorisations += first->factorisations;
  final->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return final;
}

template Expected<Certificate<Pose2>> certified_optimum(const Network<Pose2>&,
                                                        const std::vector<Pose2>&, FrameId,
                                                        const CertifyOptions&);
template Expected<Certificate<Pose3>> certified_optimum(const Network<Pose3>&,
                                                        const std::vector<Pose3>&, FrameId,
                                                        const CertifyOptions&);
template Expected<Certificate<Pose2>> certify(const Network<Pose2>&, const std::vector<Pose2>&,
                                              FrameId, const CertifyOptions&);
template Expected<Certificate<Pose3>> certify(const Network<Pose3>&, const std::vector<Pose3>&,
                                              FrameId, const CertifyOptions&);

}  // namespace atnet::graph
