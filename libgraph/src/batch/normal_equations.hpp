// Internal to libgraph: the normal equations of the stacked state — one AT's term, the system
// H = Σ Jᵀ W J, g = Σ Jᵀ W e at given poses and its factor, a linear least-squares system with
// several right-hand sides, the chordal relaxation of the rotations that starts the solve.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <memory>
#include <thread>
#include <utility>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/network/residual.hpp"
#include "batch/frame_index.hpp"
#include "batch/weights.hpp"
#include "factor/fixed_block_cholesky.hpp"

namespace atnet::graph::detail {

// One term of the normal equations: H += Jᵀ W J and g += Jᵀ W r over the blocks i and j (−1: a
// fixed frame, no rows) of size b, at the slots slot(i, i), slot(j, j) and slot(i, j) of H. The
// batch estimator, its linear solves and the recursive estimator's refactorisation all assemble
// through it.
template <class H, class G, class SlotOf, class JacI, class JacJ, class Info, class Res>
void add_normal_term(H& h, G& g, int b, int i, int j, SlotOf slot, const JacI& Ji,
                     const JacJ& Jj, const Info& W, const Res& r) {
  const auto WJi = (W * Ji).eval();
  const auto WJj = (W * Jj).eval();
  if (i >= 0) {
    h.add(slot(i, i), (Ji.transpose() * WJi).eval());
    g.middleRows(b * i, b) += WJi.transpose() * r;
  }
  if (j >= 0) {
    h.add(slot(j, j), (Jj.transpose() * WJj).eval());
    g.middleRows(b * j, b) += WJj.transpose() * r;
  }
  if (i >= 0 && j >= 0 && i != j) h.add(slot(i, j), (Ji.transpose() * WJj).eval());
}

// Chordal relaxation of the rotations (estimate.cpp): R_j = R_i R_z is linear in the rotations'
// entries (2-D: (cos, sin); 3-D: the 9 entries), weighted by each AT's rotational information;
// solved in least squares, then projected back onto rotations. Sets the free frames' rotations
// in `poses` (their translations are kept); the reference frames' are read.
template <class Pose>
Status chordal_rotations(const Network<Pose>& net, const Index& ix, const Weights<Pose>& w,
                         std::vector<Pose>& poses, const std::shared_ptr<const BlockPattern>& pattern);

// The threads a factorisation uses: `requested` (an options' `threads`), or every core for 0.
inline int factor_threads(int requested) {
  if (requested > 0) return requested;
  // (counted once: std::thread::hardware_concurrency reads the system's files at every call, and
  // the recursive estimator asks at every step; on intel that was 7% of a replay's time)
  static const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  return cores;
}

// A factor of `blocks` blocks of size b on a pattern given as its pairs, or as its analysed
// pattern (shared by the systems of one network).
using PatternPtr = std::shared_ptr<const BlockPattern>;
template <class Factor>
Factor make_factor(int b, int blocks, const std::vector<std::pair<int, int>>& pairs) {
  return Factor(b, blocks, pairs);
}
template <class Factor>
Factor make_factor(int b, int, const PatternPtr& pattern) {
  return Factor(b, pattern);
}

// H = Σ Jᵀ W J and g = Σ Jᵀ W e at given poses, over the free frames' blocks.
template <class Pose>
class NormalEquations {
 public:
  static constexpr int B = Pose::kDof;
  using Factor = FixedBlockCholesky<B>;
  NormalEquations(const Network<Pose>& net, const Index& ix, const Weights<Pose>& w)
      : NormalEquations(net, ix, w, block_pairs(net, ix)) {}
  // `pattern`: the pairs, or the analysed pattern of them.
  template <class Pattern>
  NormalEquations(const Network<Pose>& net, const Index& ix, const Weights<Pose>& w,
                  const Pattern& pattern)
      : net_(net), ix_(ix), w_(w), chol(make_factor<Factor>(B, ix.free, pattern)),
        g(B * ix.free) {
    sii_.resize(net.at_count());
    sjj_.resize(net.at_count());
    sij_.resize(net.at_count());
    for (AtId k = 0; k < net.at_count(); ++k) {
      const int i = ix.block[net.at(k).from], j = ix.block[net.at(k).to];
      if (i >= 0) sii_[k] = chol.slot(i, i);
      if (j >= 0) sjj_[k] = chol.slot(j, j);
      if (i >= 0 && j >= 0) sij_[k] = chol.slot(i, j);
    }
  }

  void linearise(const std::vector<Pose>& poses, RobustLoss loss, double scale) {
    using Jac = typename Pose::Jacobian;
    using Vec = typename Pose::Tangent;
    chol.set_zero();
    g.setZero();
    Jac Ji, Jj;
    for (AtId k = 0; k < net_.at_count(); ++k) {
      const auto& e = net_.at(k);
      const Vec err = measurement_error(e.at.mean, poses[e.from], poses[e.to], &Ji, &Jj);
      const auto& W0 = w_.information[k];
      const double rw = robust_weight(loss, scale, err.dot(W0 * err));
      const typename Pose::Covariance W = rw * W0;
      const int i = ix_.block[e.from], j = ix_.block[e.to];
      auto slot = [&](int u, int v) { return u != v ? sij_[k] : u == i ? sii_[k] : sjj_[k]; };
      add_normal_term(chol, g, B, i, j, slot, Ji, Jj, W, err);
    }
  }

 private:
  const Network<Pose>& net_;
  const Index& ix_;
  const Weights<Pose>& w_;

 public:
  Factor chol;
  Eigen::VectorXd g;

 private:
  std::vector<typename Factor::Slot> sii_, sjj_, sij_;
};

// A linear least-squares problem Σ ‖J_i x_i + J_j x_j − r‖²_W over blocks of size B, solved once;
// K right-hand sides r (the columns of X) share the one system matrix.
template <int B, int K = 1>
class LinearSystem {
 public:
  using Factor = FixedBlockCholesky<B>;
  using Vec = Eigen::Matrix<double, B, K>;
  using Mat = Eigen::Matrix<double, B, B>;
  // `pattern`: the pairs, or the analysed pattern of them.
  template <class Pattern>
  LinearSystem(int blocks, const Pattern& pattern)
      : chol_(make_factor<Factor>(B, blocks, pattern)), g_(Eigen::MatrixXd::Zero(B * blocks, K)) {}
  // Residual ρ = J_i x_i + J_j x_j − r (blocks −1 are fixed at zero contribution).
  void add(int i, int j, const Mat& Ji, const Mat& Jj, const Vec& r, const Mat& W) {
    add_normal_term(chol_, g_, B, i, j, [&](int u, int v) { return chol_.slot(u, v); }, Ji, Jj,
                    W, r);
  }
  // X (B·blocks × K), or an Error if the system matrix is not positive definite.
  Expected<Eigen::MatrixXd> solve() {
    if (chol_.blocks() == 0) return Eigen::MatrixXd(0, K);
    if (Status s = chol_.factorize(); !s) return Error{s.message()};
    return chol_.solve(g_);
  }

 public:
  Factor chol_;

 private:
  Eigen::MatrixXd g_;
};

}  // namespace atnet::graph::detail
