// Internal to libgraph: the recursive estimator's engine — the information matrix of the stacked
// state, linearised at x₀, as an IncrementalCholesky factor modified in place by each AT (a new
// frame is a new last block and a rank update, a measurement a rank update), the estimate
// x₀ ⊞ δ by partial solves, the joint marginal of any frames by sparse solves with the factor,
// re-linearisation and reordering, and the checkpoint that puts the map back when a step fails.
// Included by recursive.cpp only.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "atnet/covariance.hpp"
#include "factor/ordering.hpp"
#include "factor/incremental_cholesky.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "batch/problem.hpp"
#include "recursive/recursive_models.hpp"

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
  std::unique_ptr<IncrementalCholesky> chol;  // blocks numbered as `block`
  mutable VectorXd delta;  // the solution of H δ = −g, when delta_valid
  mutable bool delta_valid = false;
  double fill_after_order = 0.0;
  mutable RecursiveStatistics stats;
  int sensings = 0;
  int steps_since_relinearisation = 0;
  int steps_since_full_check = 0;
  double last_full_step = 0.0;  // the whole map's largest step at the last look
  // > 0: the last relinearise() stopped at its iteration limit (after this many) without
  // converging, so the estimate is not an optimum (estimate() reports kIterationLimit).
  int relinearised_to_limit = 0;

  bool linear() const { return mode == 1; }

  // What add() changes, to put back if any of its steps fails: the counts of frames, ATs and
  // factors, the linearisation point (saved in full only when a re-linearisation moves it), the
  // blocks and the bookkeeping. The factor itself is then rebuilt from those.
  struct Checkpoint {
    int frames = 0, ats = 0, blocks = 0, mode = -1, bs = B, steps = 0, full_steps = 0;
    double full_step = 0.0;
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
    c.mode = mode;
    c.bs = bs;
    c.steps = steps_since_relinearisation;
    c.full_steps = steps_since_full_check;
    c.full_step = last_full_step;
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
    steps_since_full_check = c.full_steps;
    last_full_step = c.full_step;
    const RecursiveStatistics keep = stats;
    stats = c.stats;
    stats.seconds_modify = keep.seconds_modify;
    stats.seconds_refactor = keep.seconds_refactor;
    stats.seconds_solve = keep.seconds_solve;
    delta_valid = false;
    std::string said = why + " (the AT was not added: the map is as it was before it)";
    if (!c.had_factor) {
      chol.reset();
    } else if (Status s = refactor(); !s) {
      said += "; rebuilding the previous factor failed too: " + s.message();
    }
    fill_after_order = c.fill;
    return Error{said};
  }

  // The step δ of frame f from x0: from the full solution when it is current, else by a
  // back-substitution along f's elimination-tree path only (the forward solution is kept up to
  // date by the factor's modifications).
  VectorXd step_of(FrameId f) const {
    if (delta_valid) return delta.segment(bs * block[f], bs);
    return chol->solution_block(block[f]);
  }

  void ensure_delta() const {
    if (delta_valid) return;
    Timer t(stats.seconds_solve);
    // Before the first AT there is no factor: only the reference, whose pose is fixed.
    delta = chol ? chol->solution() : VectorXd();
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

  // Builds H and b = −g at x0 over all factors, orders the blocks (AMD, the newest frame's
  // last), factors, and starts the forward solution.
  Status refactor() {
    Timer t(stats.seconds_refactor);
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
    if (!chol) {
      chol = IncrementalCholesky::make(bs);
      chol->set_threads(detail::factor_threads(o.threads));
    }
    const std::vector<int> order = amd_order(blocks, pairs, last);
    chol->begin(blocks, pairs, order);
    VectorXd e;
    MatrixXd Ji, Jj;
    for (const auto& f : factors) {
      linearise(f, x0, e, Ji, Jj);
      chol->add_term(block[f.i], block[f.j], Ji, Jj, f.W, e);
    }
    delta_valid = false;
    Status s = chol->factorize();
    if (!s && chol->failed_block() >= 0) {
      // The normal equations may be too ill-conditioned to factor where the terms themselves
      // are not (the updates took them): factor the terms, as the updates do.
      chol->begin_by_updates(blocks, order);
      for (const auto& f : factors)
        if (s = term_update(f, false); !s) break;
      if (s) s = chol->check_pivots();
    }
    if (!s) {
      if (chol->failed_block() < 0) return s;  // not a pivot: the failure says what it was
      return Error{"the information matrix is singular at frame '" +
                   detail::frame_of_block(net, block, chol->failed_block()) +
                   "': its pose is not determined by the ATs"};
    }
    fill_after_order = factor_nonzeros();
    ++stats.reorders;
    return {};
  }

  double factor_nonzeros() const { return chol->nonzeros(); }

  // The largest component of a step (NaN if any component is not finite).
  static double largest_of(const VectorXd& d) {
    if (!d.allFinite()) return std::numeric_limits<double>::quiet_NaN();
    return d.size() ? d.cwiseAbs().maxCoeff() : 0.0;
  }

  // ... of the whole map's step (a solve of the whole map).
  double largest_step() const {
    ensure_delta();
    return largest_of(delta.head(static_cast<Eigen::Index>(bs) * blocks));
  }

  // Moves the linearisation point to the estimate and refactors.
  Status relinearise_once() {
    ensure_delta();
    if (checkpoint && !checkpoint->x0) checkpoint->x0 = x0;
    for (FrameId f = 0; f < net.frame_count(); ++f) x0[f] = current(f);
    ++stats.relinearisations;
    return refactor();
  }

  // ... of the step at the frames of the newest term (by path solves).
  double newest_step() const {
    const Factor<Pose>& f = factors.back();
    double s = 0.0;
    for (FrameId u : {f.i, f.j}) {
      if (block[u] < 0) continue;
      const double su = largest_of(step_of(u));
      if (!(su <= s)) s = su;  // (a NaN is kept: std::max would drop it)
    }
    return s;
  }

  // After a step: re-linearise while the step is large, reorder when fill has grown. Once
  // relinearise_interval ATs have passed since the last re-linearisation, the step at the
  // newest AT's frames is looked at after every AT, the whole map's step (a solve of the whole
  // map) after every relinearise_interval-th — and after every AT while the last look found it
  // past half the threshold.
  Status settle(StepReport& rep) {
    ++steps_since_relinearisation;
    ++steps_since_full_check;
    if (!linear() && steps_since_relinearisation >= o.relinearise_interval) {
      bool full = steps_since_full_check >= o.relinearise_interval ||
                  last_full_step > 0.5 * o.relinearise_threshold;
      for (;;) {
        if (full) steps_since_full_check = 0;
        const double step = full ? largest_step() : newest_step();
        if (full) last_full_step = step;
        if (!std::isfinite(step)) return Error{"the recursive estimate is not finite"};
        if (step <= o.relinearise_threshold || rep.relinearisations >= o.max_relinearisations)
          break;
        if (Status s = relinearise_once(); !s) return s;
        ++rep.relinearisations;
        rep.reordered = true;
        steps_since_relinearisation = 0;
        full = true;  // after a re-linearisation, the whole step is at hand
      }
    }
    if (!rep.reordered && factor_nonzeros() > o.reorder_fill_ratio * fill_after_order + 1000.0) {
      if (Status s = refactor(); !s) return s;
      rep.reordered = true;
    }
    return {};
  }

  // The new frame n enters through factor f from the known frame: a new last block, then the
  // factor's information J W Jᵀ = (Jᵀ U)(Jᵀ U)ᵀ over both frames as a rank update.
  Status add_frame_through(const Factor<Pose>& f, FrameId n) {
    block[n] = blocks++;
    chol->append_block();
    return measurement(f);
  }

  Status measurement(const Factor<Pose>& f) {
    Timer t(stats.seconds_modify);
    delta_valid = false;
    return term_update(f, true);
  }

  // H += Jᵀ W J and g += Jᵀ W e at x0 as H + C Cᵀ and b + C z, C = Jᵀ U, z = −Uᵀ e (W = U Uᵀ).
  Status term_update(const Factor<Pose>& f, bool check) {
    VectorXd e;
    MatrixXd Ji, Jj;
    linearise(f, x0, e, Ji, Jj);
    const int bi = block[f.i], bj = block[f.j];
    return chol->update(bi, bi >= 0 ? MatrixXd(Ji.transpose() * f.U) : MatrixXd(), bj,
                        bj >= 0 ? MatrixXd(Jj.transpose() * f.U) : MatrixXd(),
                        -f.U.transpose() * e, check);
  }

  // The joint covariance of the frames' global poses (B per frame, zero for the reference and,
  // without angular error, for the rotations): H⁻¹ at their blocks.
  MatrixXd joint_covariance(const std::vector<FrameId>& frames) const {
    const int nf = static_cast<int>(frames.size());
    MatrixXd S = MatrixXd::Zero(B * nf, B * nf);
    if (!chol) return S;
    std::vector<int> blocks_of, owner;  // a frame's block, and its place in S
    for (int a = 0; a < nf; ++a) {
      if (block[frames[a]] < 0) continue;
      blocks_of.push_back(block[frames[a]]);
      owner.push_back(a);
    }
    if (blocks_of.empty()) return S;
    const MatrixXd inv = chol->inverse_blocks(blocks_of);
    for (std::size_t u = 0; u < owner.size(); ++u)
      for (std::size_t v = 0; v < owner.size(); ++v)
        S.block(B * owner[u], B * owner[v], bs, bs) = inv.block(bs * u, bs * v, bs, bs);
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
