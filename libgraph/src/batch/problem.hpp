// Internal to libgraph: the pieces of the least-squares problem shared by the batch estimator,
// the marginals and the recursive estimator (weights of the ATs, the block index of the frames,
// the normal equations and their terms, the translation-only model, the relative AT from a joint
// covariance, the messages they share).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "atnet/covariance.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "factor/fixed_block_cholesky.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/graph/network/residual.hpp"

namespace atnet::graph::detail {

constexpr bool is2d(int dof) { return dof == 3; }

// ---- per-AT weights -------------------------------------------------------------------------

template <class Pose>
struct Weights {
  std::vector<typename Pose::Covariance> information;  // g2o local error; empty if singular
  std::vector<char> regular;                           // information exists
  bool rotations_exact = true;                         // every AT has an exactly known rotation
};

// The weight of one AT: the information over g2o's local error (the file's own, or converted
// from the covariance), whether it exists, and whether the AT's rotation is exactly known.
template <class Pose>
struct EdgeWeight {
  typename Pose::Covariance information = Pose::Covariance::Zero();
  bool regular = false;
  bool rotation_exact = false;
};

template <class Pose>
EdgeWeight<Pose> edge_weight(const Edge<Pose>& e) {
  constexpr int kT = is2d(Pose::kDof) ? 2 : 3, kR = Pose::kDof - kT;
  EdgeWeight<Pose> w;
  if (e.file_noise && e.file_noise->model == NoiseModel::kG2oLocal) {
    w.information = e.file_noise->information;
    w.regular = true;
    return w;
  }
  auto info = information_from_covariance(e.at.mean, e.at.cov, NoiseModel::kG2oLocal);
  if (info) {
    w.information = info.value();
    w.regular = true;
  }
  w.rotation_exact = e.at.cov.template bottomRightCorner<kR, kR>().isZero(0.0) &&
                     e.at.cov.template topRightCorner<kT, kR>().isZero(0.0);
  return w;
}

template <class Pose>
std::string singular_covariance_message(const Network<Pose>& net, const Edge<Pose>& e) {
  const auto ev = e.at.cov.diagonal();
  return "AT '" + e.name + "' (" + net.frame(e.from).name + " -> " + net.frame(e.to).name +
         ") has a singular or near-singular covariance (variances from " +
         std::to_string(ev.minCoeff()) + " to " + std::to_string(ev.maxCoeff()) +
         "): the global estimator needs well-conditioned positive-definite covariances, except "
         "in networks without angular error. The reducer handles exact components.";
}

// An AT without angular error is weighted by its translation information: the translation
// covariance must then be positive definite (an exactly known translation has no finite weight;
// the reducer handles it).
template <class Pose>
Status translation_weighable(const Edge<Pose>& e, const std::string& from, const std::string& to) {
  constexpr int kT = is2d(Pose::kDof) ? 2 : 3;
  const Eigen::Matrix<double, kT, kT> C = e.at.cov.template topLeftCorner<kT, kT>();
  Eigen::LLT<Eigen::Matrix<double, kT, kT>> llt(C);
  const double scale = C.diagonal().maxCoeff();
  if (llt.info() == Eigen::Success && scale > 0 &&
      llt.matrixLLT().diagonal().cwiseAbs2().minCoeff() > 1e-14 * scale)
    return {};
  return Error{"AT '" + e.name + "' (" + from + " -> " + to + ") has an exactly known (or singular) translation covariance: the estimators "
               "weight every AT by its information, which would be infinite. The reducer "
               "handles exact ATs (atnet reduce, or the reduce query method)."};
}

template <class Pose>
Expected<Weights<Pose>> weights_of(const Network<Pose>& net) {
  Weights<Pose> w;
  w.information.resize(net.at_count());
  w.regular.assign(net.at_count(), 0);
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const EdgeWeight<Pose> ew = edge_weight(e);
    w.information[k] = ew.information;
    w.regular[k] = ew.regular;
    if (!ew.rotation_exact) {
      w.rotations_exact = false;
      if (!ew.regular) return Error{singular_covariance_message(net, e)};
    } else if (Status s = translation_weighable(e, net.frame(e.from).name, net.frame(e.to).name);
               !s) {
      return Error{s.message()};
    }
  }
  return w;
}

struct Index {
  std::vector<int> block;  // per frame: its block, or −1 for a reference frame
  int free = 0;
};

// The name of the frame whose block is `b` ("?" if none), given each frame's block.
template <class Pose>
std::string frame_of_block(const Network<Pose>& net, const std::vector<int>& block, int b) {
  for (FrameId f = 0; f < net.frame_count() && f < static_cast<FrameId>(block.size()); ++f)
    if (block[f] == b) return net.frame(f).name;
  return "?";
}
template <class Pose>
std::string frame_of_block(const Network<Pose>& net, const Index& ix, int b) {
  return frame_of_block(net, ix.block, b);
}

// "N frame(s) are not connected to the reference frame 'r' by any chain of ATs: a, b, ..." for
// `count` items of which `listed` are named (callers list the first few).
inline std::string not_connected_message(int count, const std::string& items,
                                         const std::string& reference,
                                         const std::vector<std::string>& listed) {
  std::string msg = std::to_string(count) + " " + items +
                    " not connected to the reference frame '" + reference +
                    "' by any chain of ATs: ";
  for (std::size_t k = 0; k < listed.size(); ++k) msg += (k ? ", " : "") + listed[k];
  if (count > static_cast<int>(listed.size())) msg += ", ...";
  return msg;
}

// An AT z between poses xi and xj where every rotation is exactly known closes its loop only if
// the rotations agree (to 1e-9 rad); `what` names the AT in the message.
template <class Pose>
Status check_exact_rotation_loop(const std::string& what, const Pose& xi, const Pose& xj,
                                 const Pose& z) {
  constexpr int kR = Pose::kDof == 3 ? 1 : 3;
  const double gap = minus(between(xi, xj), z).template tail<kR>().norm();
  if (gap > 1e-9) {
    return Error{what + " closes a loop of exactly known rotations with a rotation error of " +
                 std::to_string(gap) + " rad"};
  }
  return {};
}

// The AT of frame b relative to frame a from their global poses and the joint covariance of the
// poses' perturbations (blocks Σ_aa, Σ_ab, Σ_bb): J Σ Jᵀ with J = [J_a J_b] of between().
template <class Pose, class Block>
ApproxTransform<Pose> relative_from_joint(const Pose& xa, const Pose& xb, const Block& Saa,
                                          const Block& Sab, const Block& Sbb) {
  using Cov = typename Pose::Covariance;
  typename Pose::Jacobian Ja, Jb;
  const Pose mean = between(xa, xb, &Ja, &Jb);
  const Cov JaSabJb = Ja * Cov(Sab) * Jb.transpose();
  return {mean, symmetrized(Cov(Ja * Cov(Saa) * Ja.transpose() + Jb * Cov(Sbb) * Jb.transpose() +
                                JaSabJb + JaSabJb.transpose()))};
}

inline Index index_frames(int frames, const std::vector<FrameId>& ref) {
  Index ix;
  std::vector<char> is_ref(frames, 0);
  for (FrameId f : ref) is_ref[f] = 1;
  ix.block.resize(frames);
  for (int f = 0; f < frames; ++f) ix.block[f] = is_ref[f] ? -1 : ix.free++;
  return ix;
}

template <class Pose>
std::vector<std::pair<int, int>> block_pairs(const Network<Pose>& net, const Index& ix) {
  std::vector<std::pair<int, int>> pairs;
  pairs.reserve(net.at_count());
  for (const auto& e : net.ats()) {
    const int a = ix.block[e.from], b = ix.block[e.to];
    if (a >= 0 && b >= 0 && a != b) pairs.push_back({a, b});
  }
  return pairs;
}

inline double robust_weight(RobustLoss loss, double scale, double s) {
  switch (loss) {
    case RobustLoss::kNone:
      return 1.0;
    case RobustLoss::kHuber:
      return s <= scale * scale ? 1.0 : scale / std::sqrt(s);
    case RobustLoss::kCauchy:
      return 1.0 / (1.0 + s / (scale * scale));
  }
  return 1.0;
}

inline double robust_cost(RobustLoss loss, double scale, double s) {
  switch (loss) {
    case RobustLoss::kNone:
      return s;
    case RobustLoss::kHuber:
      return s <= scale * scale ? s : 2.0 * scale * std::sqrt(s) - scale * scale;
    case RobustLoss::kCauchy:
      return scale * scale * std::log1p(s / (scale * scale));
  }
  return s;
}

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

// Every frame connected to a reference frame by a chain of ATs, or an Error naming the first
// few that are not (estimate.cpp).
template <class Pose>
Status check_connected(const Network<Pose>& net, const std::vector<FrameId>& ref);

// Chordal relaxation of the rotations (estimate.cpp): R_j = R_i R_z is linear in the rotations'
// entries (2-D: (cos, sin); 3-D: the 9 entries), weighted by each AT's rotational information;
// solved in least squares, then projected back onto rotations. Sets the free frames' rotations
// in `poses` (their translations are kept); the reference frames' are read.
template <class Pose>
Status chordal_rotations(const Network<Pose>& net, const Index& ix, const Weights<Pose>& w,
                         std::vector<Pose>& poses, const std::shared_ptr<const BlockPattern>& pattern);

// The threads a factorisation uses: `requested` (an options' `threads`), or every core for 0.
inline int factor_threads(int requested) {
  return requested > 0 ? requested : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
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

// Translations given fixed rotations: the translation part of g2o's error,
// e_t = R_zᵀ (R_iᵀ (t_j − t_i) − t_z) = A (t_j − t_i) − b with A = R_zᵀ R_iᵀ and b = R_zᵀ t_z,
// is linear in the translations (the model of a network without angular error).
template <class Pose>
struct TranslationModel {
  static constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  Eigen::Matrix<double, kT, kT> A;
  Eigen::Matrix<double, kT, 1> b;
};
template <class Pose>
TranslationModel<Pose> translation_model(const Pose& z, const Pose& xi) {
  using M = Eigen::Matrix<double, TranslationModel<Pose>::kT, TranslationModel<Pose>::kT>;
  const M RzT = M(z.rotation()).transpose();
  return {RzT * M(xi.rotation()).transpose(), RzT * z.translation()};
}
template <class Pose>
using TranslationInformation =
    std::vector<Eigen::Matrix<double, Pose::kDof == 3 ? 2 : 3, Pose::kDof == 3 ? 2 : 3>>;

// The normal equations of the translations given the poses' rotations.
template <class Pose, class System>
void build_translation_system(const Network<Pose>& net, const Index& ix,
                              const TranslationInformation<Pose>& info_t,
                              const std::vector<Pose>& poses, System& sys) {
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const auto m = translation_model(e.at.mean, poses[e.from]);
    const int i = ix.block[e.from], j = ix.block[e.to];
    // Residual ρ = A t_j − A t_i − b, with the fixed frames' terms moved into r.
    auto r = m.b;
    if (i < 0) r += m.A * poses[e.from].translation();
    if (j < 0) r -= m.A * poses[e.to].translation();
    sys.add(i, j, -m.A, m.A, r, info_t[k]);
  }
}

// `pattern`: the analysed block pattern of the network's free frames (analysed here if null).
template <class Pose>
Status solve_translations(const Network<Pose>& net, const Index& ix,
                          const TranslationInformation<Pose>& info_t, std::vector<Pose>& poses,
                          PatternPtr pattern = nullptr) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  using Vec = Eigen::Matrix<double, kT, 1>;
  if (!pattern) pattern = BlockPattern::analyse(ix.free, block_pairs(net, ix));
  LinearSystem<kT> sys(ix.free, pattern);
  build_translation_system(net, ix, info_t, poses, sys);
  auto x = sys.solve();
  if (!x) return Error{"translation solve: " + x.error().message};
  for (FrameId f = 0; f < net.frame_count(); ++f) {
    const int b = ix.block[f];
    if (b < 0) continue;
    const Vec t = x.value().col(0).template segment<kT>(kT * b);
    if constexpr (kT == 2) {
      poses[f] = Pose2(t.x(), t.y(), poses[f].theta());
    } else {
      poses[f] = Pose3(t, poses[f].q);
    }
  }
  return {};
}

// The information of an AT's translation given its (exact) rotation, over the local error.
template <class Pose>
Eigen::Matrix<double, Pose::kDof == 3 ? 2 : 3, Pose::kDof == 3 ? 2 : 3> translation_information_of(
    const Edge<Pose>& e, const EdgeWeight<Pose>& w) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  if (w.regular) return w.information.template topLeftCorner<kT, kT>();  // given the rotations
  // Exact rotation: the local translation covariance R_zᵀ C_tt R_z, inverted.
  const Eigen::Matrix<double, kT, kT> R = e.at.mean.rotation();
  const Eigen::Matrix<double, kT, kT> local =
      R.transpose() * e.at.cov.template topLeftCorner<kT, kT>() * R;
  return local.inverse();
}

template <class Pose>
TranslationInformation<Pose> translation_information(const Network<Pose>& net,
                                                     const Weights<Pose>& w) {
  TranslationInformation<Pose> out(net.at_count());
  for (AtId k = 0; k < net.at_count(); ++k) {
    EdgeWeight<Pose> ew;
    ew.information = w.information[k];
    ew.regular = w.regular[k];
    out[k] = translation_information_of(net.at(k), ew);
  }
  return out;
}

}  // namespace atnet::graph::detail
