// Internal to libgraph: the recursive estimator's engine — the information matrix of the stacked
// state, linearised at x₀, as a CHOLMOD factor modified in place by each AT (a new frame is a
// row addition, a measurement a rank update), the estimate x₀ ⊞ δ by partial solves, the joint
// marginal of any frames by sparse solves with the factor, re-linearisation and reordering, and
// the checkpoint that puts the map back when a step fails. Included by recursive.cpp only.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "atnet/covariance.hpp"
#include "atnet/graph/block_cholesky.hpp"
#include "atnet/graph/recursive.hpp"
#include "path_solve.hpp"
#include "problem.hpp"
#include "recursive_models.hpp"

namespace atnet::graph {
namespace recursive_detail {

// Adds the seconds since construction to a counter when it goes out of scope.
class Timer {
 public:
  explicit Timer(double& sink) : sink_(sink), t0_(std::chrono::steady_clock::now()) {}
  ~Timer() {
    sink_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  }
  Timer(const Timer&) = delete;
  Timer& operator=(const Timer&) = delete;

 private:
  double& sink_;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace recursive_detail

template <class Pose>
struct RecursiveEstimator<Pose>::Impl {
  using MatrixXd = Eigen::MatrixXd;
  using VectorXd = Eigen::VectorXd;
  template <class P>
  using Factor = detail::Factor<P>;
  using Timer = recursive_detail::Timer;

  static constexpr int B = Pose::kDof;
  static constexpr int kT = B == 3 ? 2 : 3;
  static constexpr int kR = B - kT;

  RecursiveOptions o;
  Network<Pose> net;
  FrameId ref = -1;
  int mode = -1;  // −1 undecided, 0 with angular error, 1 without (translations only)
  int bs = B;
  std::vector<int> block;  // per frame, −1 for the reference
  int blocks = 0;
  std::vector<Pose> x0;  // the linearisation point, per frame
  std::vector<Factor<Pose>> factors;
  std::unique_ptr<BlockCholesky> chol;
  int capacity = 0;
  VectorXd g;              // over capacity·bs rows (H's order)
  mutable VectorXd delta;  // the solution of H δ = −g, when delta_valid
  mutable bool delta_valid = false;
  mutable std::vector<double> work;
  double fill_after_order = 0.0;
  mutable RecursiveStatistics stats;
  int sensings = 0;
  int steps_since_relinearisation = 0;
  int steps_since_fill_check = 0;
  mutable std::vector<double> wide;
  mutable std::vector<char> mark;

  bool linear() const { return mode == 1; }

  // What add() changes, to put back if any of its steps fails: the counts of frames, ATs and
  // factors, the linearisation point (saved in full only when a re-linearisation moves it), the
  // blocks and the bookkeeping. The factor itself is then rebuilt from those.
  struct Checkpoint {
    int frames = 0, ats = 0, blocks = 0, capacity = 0, mode = -1, bs = B, steps = 0, fill_steps = 0;
    std::size_t factors = 0;
    double fill = 0.0;
    bool had_factor = false;
    RecursiveStatistics stats;
    std::optional<std::vector<Pose>> x0;  // set by the first re-linearisation inside the step
  };
  std::optional<Checkpoint> checkpoint;

  void begin_step() {
    Checkpoint c;
    c.frames = net.frame_count();
    c.ats = net.at_count();
    c.blocks = blocks;
    c.capacity = capacity;
    c.mode = mode;
    c.bs = bs;
    c.steps = steps_since_relinearisation;
    c.fill_steps = steps_since_fill_check;
    c.factors = factors.size();
    c.fill = fill_after_order;
    c.had_factor = chol != nullptr;
    c.stats = stats;
    checkpoint = std::move(c);
  }

  // Undoes the step begun last: the map as it was, its estimate re-derived from the same factors
  // at the same linearisation point. `why` is the failure, returned with the rollback said.
  Error roll_back(const std::string& why) {
    Checkpoint c = std::move(*checkpoint);
    checkpoint.reset();
    net.truncate(c.frames, c.ats);
    factors.resize(c.factors);
    block.resize(c.frames);
    if (c.x0) x0 = std::move(*c.x0);
    x0.resize(c.frames);
    blocks = c.blocks;
    mode = c.mode;
    bs = c.bs;
    steps_since_relinearisation = c.steps;
    steps_since_fill_check = c.fill_steps;
    const RecursiveStatistics keep = stats;
    stats = c.stats;
    stats.seconds_modify = keep.seconds_modify;
    stats.seconds_refactor = keep.seconds_refactor;
    stats.seconds_solve = keep.seconds_solve;
    delta_valid = false;
    std::string said = why + " (the AT was not added: the map is as it was before it)";
    if (!c.had_factor) {
      chol.reset();
      capacity = 0;
    } else if (Status s = refactor(c.capacity); !s) {
      said += "; rebuilding the previous factor failed too: " + s.message();
    }
    fill_after_order = c.fill;
    return Error{said};
  }

  detail::FactorColumns columns() const {
    const auto L = chol->ldl();
    return {L.n, L.p, L.nz, L.i, L.x, true};
  }

  // The step δ of frame f from x0: from the full solution when it is current, else by a
  // back-substitution along f's elimination-tree path only (the forward solution is kept up to
  // date by the factor's modifications): δ_j = y_j / D_j − Σ_i L_ij δ_i over j's ancestors i.
  VectorXd step_of(FrameId f) const {
    const int b = block[f];
    if (delta_valid) return delta.segment(bs * b, bs);
    const auto L = chol->ldl();
    const double* y = chol->forward();
    const std::vector<int> starts = positions(f);
    if (work.size() < static_cast<std::size_t>(L.n)) work.assign(L.n, 0.0);
    const std::vector<int> path = detail::etree_paths(columns(), starts, mark);
    for (auto it = path.rbegin(); it != path.rend(); ++it) {
      const int j = *it;
      double v = y[j] / L.x[L.p[j]];
      for (int q = L.p[j] + 1; q < L.p[j] + L.nz[j]; ++q) v -= L.x[q] * work[L.i[q]];
      work[j] = v;
    }
    VectorXd out(bs);
    for (int r = 0; r < bs; ++r) out(r) = work[starts[r]];
    for (int j : path) work[j] = 0.0;
    return out;
  }

  void ensure_delta() const {
    if (delta_valid) return;
    Timer t(stats.seconds_solve);
    // Before the first AT there is no factor: only the reference, whose pose is fixed.
    delta = chol ? chol->back_solve() : VectorXd();
    delta_valid = true;
  }

  Pose current(FrameId f) const {
    const int b = block[f];
    if (b < 0) return x0[f];
    const VectorXd d = step_of(f);
    if (linear()) {
      const Eigen::Matrix<double, kT, 1> t = x0[f].translation() + d;
      if constexpr (B == 3) {
        return Pose2(t.x(), t.y(), x0[f].theta());
      } else {
        return Pose3(t, x0[f].q);
      }
    }
    return plus(x0[f], typename Pose::Tangent(d));
  }

  void linearise(const Factor<Pose>& f, const std::vector<Pose>& xs, VectorXd& e, MatrixXd& Ji,
                 MatrixXd& Jj) const {
    detail::linearise(f, xs, linear(), e, Ji, Jj);
  }

  double chi2() const {
    ensure_delta();
    std::vector<Pose> xs(net.frame_count());
    for (FrameId f = 0; f < net.frame_count(); ++f) xs[f] = current(f);
    double s = 0.0;
    VectorXd e;
    MatrixXd Ji, Jj;
    for (const auto& f : factors) {
      linearise(f, xs, e, Ji, Jj);
      s += e.dot(f.W * e);
    }
    return s;
  }

  std::vector<int> positions(FrameId f) const {
    std::vector<int> out;
    if (block[f] < 0) return out;
    for (int r = 0; r < bs; ++r) out.push_back(chol->position(bs * block[f] + r));
    return out;
  }

  // Builds H and g at x0 over all factors, orders (AMD over the blocks present, then the free
  // capacity in order, so new frames are eliminated last), factors and converts to L D Lᵀ.
  Status refactor(int new_capacity) {
    Timer t(stats.seconds_refactor);
    if (Status s = build_factor(new_capacity); !s) return s;
    chol->start_forward(-g);
    delta_valid = false;
    return {};
  }

  Status build_factor(int new_capacity) {
    capacity = new_capacity;
    std::vector<std::pair<int, int>> pairs;
    pairs.reserve(factors.size());
    for (const auto& f : factors) {
      const int a = block[f.i], b = block[f.j];
      if (a >= 0 && b >= 0 && a != b) pairs.push_back({a, b});
    }
    // The newest frame is eliminated last: the robot's queries and the next motion and loop
    // closures touch it, and its path to the root of the elimination tree is then short.
    std::vector<int> last;
    if (blocks > 1) last.push_back(blocks - 1);
    std::vector<int> order = BlockCholesky::amd_order(blocks, pairs, last);
    for (int b = blocks; b < capacity; ++b) order.push_back(b);
    chol = std::make_unique<BlockCholesky>(bs, capacity, pairs, order,
                                           BlockCholesky::FactorKind::kSimplicialLdl);
    g = VectorXd::Zero(static_cast<Eigen::Index>(bs) * capacity);
    VectorXd e;
    MatrixXd Ji, Jj;
    for (const auto& f : factors) {
      linearise(f, x0, e, Ji, Jj);
      detail::add_normal_term(*chol, g, bs, block[f.i], block[f.j],
                              [&](int u, int v) { return chol->slot(u, v); }, Ji, Jj, f.W, e);
    }
    for (int k = bs * blocks; k < bs * capacity; ++k) chol->add_diagonal(k, 1.0);
    if (Status s = chol->factorize(); !s) {
      if (chol->failed_block() < 0) return s;  // CHOLMOD itself failed
      return Error{"the information matrix is singular at frame '" +
                   detail::frame_of_block(net, block, chol->failed_block()) +
                   "': its pose is not determined by the ATs"};
    }
    if (Status s = chol->to_ldl(); !s) return s;
    fill_after_order = factor_nonzeros();
    ++stats.reorders;
    return {};
  }

  double factor_nonzeros() const {
    const auto L = chol->ldl();
    double s = 0.0;
    for (int j = 0; j < L.n; ++j) s += L.nz[j];
    return s;
  }

  double largest_step() const {
    ensure_delta();
    return blocks ? delta.head(static_cast<Eigen::Index>(bs) * blocks).cwiseAbs().maxCoeff() : 0.0;
  }

  Status check_finite() const {
    ensure_delta();
    if (!delta.allFinite()) return Error{"the recursive estimate is not finite"};
    return {};
  }

  // Moves the linearisation point to the estimate and refactors.
  Status relinearise_once() {
    ensure_delta();
    if (checkpoint && !checkpoint->x0) checkpoint->x0 = x0;
    for (FrameId f = 0; f < net.frame_count(); ++f) x0[f] = current(f);
    ++stats.relinearisations;
    return refactor(capacity);
  }

  // After a step: re-linearise while the step is large, reorder when fill has grown.
  Status settle(StepReport& rep) {
    ++steps_since_relinearisation;
    if (!linear() && steps_since_relinearisation >= o.relinearise_interval) {
      while (rep.relinearisations < o.max_relinearisations &&
             largest_step() > o.relinearise_threshold) {
        if (Status s = relinearise_once(); !s) return s;
        ++rep.relinearisations;
        rep.reordered = true;
        steps_since_relinearisation = 0;
      }
      if (Status s = check_finite(); !s) return s;
    }
    // (the fill is a sum over the factor's columns: looked at every 16th step, not every one)
    if (!rep.reordered && ++steps_since_fill_check >= 16) {
      steps_since_fill_check = 0;
      if (factor_nonzeros() <= o.reorder_fill_ratio * fill_after_order + 1000.0) return {};
      if (Status s = refactor(capacity); !s) return s;
      rep.reordered = true;
    }
    return {};
  }

  // The new frame n enters through factor f from the known frame o.
  Status add_frame_through(const Factor<Pose>& f, FrameId n) {
    if (blocks == capacity) {
      if (Status s = refactor(std::max(64, 2 * capacity)); !s) return s;
    }
    Timer t(stats.seconds_modify);
    block[n] = blocks++;
    VectorXd e;
    MatrixXd Ji, Jj;
    linearise(f, x0, e, Ji, Jj);
    const bool n_is_j = f.j == n;
    const FrameId known = n_is_j ? f.i : f.j;
    const MatrixXd& Jn = n_is_j ? Jj : Ji;
    const MatrixXd& Jo = n_is_j ? Ji : Jj;
    const MatrixXd Hnn = Jn.transpose() * f.W * Jn;
    const std::vector<int> pn = positions(n), po = positions(known);
    MatrixXd Hon;
    if (!po.empty()) {
      // The known frame's information first: before it, the new frame's Schur complement
      // would be singular (H_nn − H_no H_oo⁻¹ H_on = 0 for a frame seen by one AT).
      Hon = Jo.transpose() * f.W * Jn;
      BlockCholesky::SparseColumn db;
      add_gradient(known, Jo.transpose() * f.W * e, db);
      if (Status s = chol->update(columns_of({known}, {&Jo}, f.U), false, db); !s) return s;
    }
    g.segment(bs * block[n], bs) = Jn.transpose() * f.W * e;
    for (int r = 0; r < bs; ++r) {
      std::vector<int> rows;
      std::vector<double> values;
      for (int q = 0; q < static_cast<int>(po.size()); ++q) {
        rows.push_back(po[q]);
        values.push_back(Hon(q, r));
      }
      for (int q = 0; q <= r; ++q) {
        rows.push_back(pn[q]);
        values.push_back(Hnn(q, r));
      }
      if (Status s = chol->add_row(pn[r], rows, values, -g(bs * block[n] + r)); !s) return s;
    }
    delta_valid = false;
    return {};
  }

  // g += dg on frame f's rows, recording the change of the right-hand side −g by position.
  void add_gradient(FrameId f, const VectorXd& dg, BlockCholesky::SparseColumn& db) {
    const int b = block[f];
    if (b < 0) return;
    g.segment(bs * b, bs) += dg;
    const std::vector<int> p = positions(f);
    for (int r = 0; r < bs; ++r) db.push_back({p[r], -dg(r)});
  }

  // The columns of C = [J₁ᵀ U; J₂ᵀ U; …] over the given frames' rows (C Cᵀ = Jᵀ W J for
  // W = U Uᵀ), in factor positions; reference frames have no rows.
  std::vector<BlockCholesky::SparseColumn> columns_of(const std::vector<FrameId>& frames,
                                                      const std::vector<const MatrixXd*>& J,
                                                      const MatrixXd& U) const {
    std::vector<std::pair<int, int>> rows;  // (position, row in C)
    for (std::size_t k = 0; k < frames.size(); ++k) {
      const std::vector<int> p = positions(frames[k]);
      for (int r = 0; r < static_cast<int>(p.size()); ++r)
        rows.push_back({p[r], static_cast<int>(k) * bs + r});
    }
    std::vector<BlockCholesky::SparseColumn> out;
    if (rows.empty()) return out;
    std::sort(rows.begin(), rows.end());
    MatrixXd C(static_cast<Eigen::Index>(frames.size()) * bs, U.cols());
    for (std::size_t k = 0; k < frames.size(); ++k)
      C.middleRows(static_cast<Eigen::Index>(k) * bs, bs) = J[k]->transpose() * U;
    for (int c = 0; c < C.cols(); ++c) {
      BlockCholesky::SparseColumn col;
      // (zeros kept: the rows whose right-hand side changes must be in C's pattern)
      for (auto [pos, r] : rows) col.push_back({pos, C(r, c)});
      out.push_back(std::move(col));
    }
    return out;
  }

  Status measurement(const Factor<Pose>& f) {
    Timer t(stats.seconds_modify);
    VectorXd e;
    MatrixXd Ji, Jj;
    linearise(f, x0, e, Ji, Jj);
    BlockCholesky::SparseColumn db;
    add_gradient(f.i, Ji.transpose() * f.W * e, db);
    add_gradient(f.j, Jj.transpose() * f.W * e, db);
    delta_valid = false;
    return chol->update(columns_of({f.i, f.j}, {&Ji, &Jj}, f.U), false, db);
  }

  // The joint covariance of the frames' global poses (B per frame, zero for the reference and,
  // without angular error, for the rotations), from sparse solves with the factor:
  // Σ_uv = Σ_k ŷ_u[k] ŷ_v[k] with ŷ = D^(-1/2) L⁻¹ e at the rows' positions (path_solve.hpp).
  MatrixXd joint_covariance(const std::vector<FrameId>& frames) const {
    const int nf = static_cast<int>(frames.size());
    MatrixXd S = MatrixXd::Zero(B * nf, B * nf);
    if (!chol) return S;
    std::vector<int> starts, owner;  // position, and its row in S
    for (int a = 0; a < nf; ++a) {
      const std::vector<int> p = positions(frames[a]);
      for (int r = 0; r < static_cast<int>(p.size()); ++r) {
        starts.push_back(p[r]);
        owner.push_back(B * a + r);
      }
    }
    const int m = static_cast<int>(starts.size());
    if (m == 0) return S;
    const detail::FactorColumns L = columns();
    const std::vector<int> path = detail::etree_paths(L, starts, mark);
    detail::forward_paths(L, starts, path, wide);
    MatrixXd acc = MatrixXd::Zero(m, m);
    for (int j : path) {
      double* wj = &wide[static_cast<std::size_t>(m) * j];
      for (int r = 0; r < m; ++r)
        for (int c = 0; c <= r; ++c) acc(r, c) += wj[r] * wj[c];
      std::fill_n(wj, m, 0.0);
    }
    for (int r = 0; r < m; ++r)
      for (int c = 0; c <= r; ++c) S(owner[r], owner[c]) = S(owner[c], owner[r]) = acc(r, c);
    return S;
  }

  ApproxTransform<Pose> relative(FrameId a, FrameId b) const {
    const MatrixXd S = joint_covariance({a, b});
    return detail::relative_from_joint(current(a), current(b), S.topLeftCorner<B, B>(),
                                       S.topRightCorner<B, B>(), S.bottomRightCorner<B, B>());
  }

  Status check_frame(FrameId f) const {
    if (f < 0 || f >= net.frame_count()) return Error{"frame id out of range"};
    return {};
  }
};

}  // namespace atnet::graph
