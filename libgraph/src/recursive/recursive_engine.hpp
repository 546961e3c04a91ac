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
#include <deque>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "atnet/covariance.hpp"
#include "factor/ordering.hpp"
#include "factor/incremental_cholesky.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "batch/problem.hpp"
#include "recursive/aside_factor.hpp"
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
  // The terms in log order (a deque: a committed term never moves, as a factor built aside
  // reads it on its own thread).
  std::deque<Factor<Pose>> factors;
  std::unique_ptr<IncrementalCholesky> chol;  // blocks numbered as `block`
  // A refactorisation being built on the second thread (after `factors`: it goes first), what
  // the step's settle() asked for (started when the step commits), and whether the last one
  // built aside failed (the next is then done in the step, where a failure is reported).
  std::unique_ptr<recursive_detail::AsideFactor<Pose>> aside;
  enum class Wanted { kNothing, kReorder, kLook } wanted = Wanted::kNothing;
  bool aside_failed = false;
  bool large = false;  // the factor has reached the size use_aside() calls large
  // What the step began by adopting (reported by its settle()).
  AdoptedFactor adopted = AdoptedFactor::kNone;
  mutable VectorXd delta;  // the solution of H δ = −g, when delta_valid
  mutable bool delta_valid = false;
  // The factor's nonzeros right after its last fresh order (or its adoption): what fill
  // growth (reorder_fill_ratio) and a large map (use_aside) are measured against.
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
    adopt_aside();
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
    stats.seconds_aside = keep.seconds_aside;
    stats.asides_dropped = keep.asides_dropped;  // (dropped all the same)
    delta_valid = false;
    std::string said = why + " (the AT was not added: the map is as it was before it)";
    fill_after_order = c.fill;  // (a rebuild below is a fresh order: refactor() sets its size)
    if (!c.had_factor) {
      chol.reset();
    } else if (Status s = refactor(); !s) {
      said += "; rebuilding the previous factor failed too: " + s.message();
    }
    wanted = Wanted::kNothing;
    adopted = AdoptedFactor::kNone;  // (an adoption at the start of a failed step: reported by none)
    return Error{said};
  }

  // The step succeeded: its term goes to the factor being built aside, or the refactorisation
  // its settle() asked for is started aside (with its term among the rest).
  void commit() {
    const Checkpoint c = std::move(*checkpoint);
    checkpoint.reset();
    if (wanted != Wanted::kNothing) {
      start_aside(wanted == Wanted::kLook);
      wanted = Wanted::kNothing;
    } else if (aside) {
      for (std::size_t k = c.factors; k < factors.size(); ++k) {
        const bool brings = k == c.factors && net.frame_count() > c.frames;
        const FrameId n = brings ? c.frames : -1;
        aside->hand_over(&factors[k], n, brings ? x0[n] : Pose());
      }
    }
  }

  // Whether a refactorisation is built aside rather than in the step: a large enough factor
  // (a small one is refactored faster than a thread starts) and a second thread allowed. Large
  // is refactor_aside_nonzeros in a fresh order (what a refactorisation in the step costs), or
  // kGrownLarge times that as the factor has grown by updates since (a map closing loops so
  // fast that its next fresh order will be large too). Once large, a map stays so (a fresh
  // order shrinks its factor, but not for long).
  // (by the factor as it is alone, kGrownLarge 1, M3500 and manhattanOlson3500 go aside when
  // their factors grow past 200,000 between orderings, though a fresh order brings them back
  // to 190,000: their online chi2 in frame order was 140.6 and 147.8, against 137.925 and
  // 146.079 in the step; by the fresh order alone, city10000 refactors in the step at 157,000
  // nonzeros where its factor first outgrows the memory it had, 6.2-7.4 ms)
  static constexpr double kGrownLarge = 1.25;
  bool use_aside() {
    if (aside_failed || o.refactor_aside_nonzeros < 0 || !chol ||
        detail::factor_threads(o.threads) < 2)
      return false;
    if (fill_after_order >= o.refactor_aside_nonzeros ||
        factor_nonzeros() >= kGrownLarge * o.refactor_aside_nonzeros)
      large = true;
    return large;
  }

  // A refactorisation aside at x0, in a fresh order; with `look`, the worker then looks at the
  // step of every frame and re-linearises where it exceeds the threshold (no step here solves
  // the whole map for it).
  void start_aside(bool look) {
    typename recursive_detail::AsideFactor<Pose>::Start s;
    s.terms.reserve(factors.size());
    for (const auto& f : factors) s.terms.push_back(&f);
    s.x0 = x0;
    s.block = block;
    s.blocks = blocks;
    s.block_size = bs;
    s.threads = std::max(1, detail::factor_threads(o.threads) - 1);
    s.linear = linear();
    s.check_threshold = look ? o.relinearise_threshold : -1.0;
    s.wait_ms = o.refactor_aside_wait_ms;
    aside = std::make_unique<recursive_detail::AsideFactor<Pose>>(std::move(s));
  }

  // At the start of a step: the factor built aside, once it holds every term, becomes the
  // current one. One that failed is dropped, and the next refactorisation is done in a step.
  void adopt_aside() {
    if (!aside) return;
    aside->pace();
    if (!aside->ready()) return;
    auto r = aside->take();
    aside.reset();
    if (!r.status || r.x0.size() != x0.size()) {
      aside_failed = true;
      return;
    }
    aside_failed = false;
    // (the old factor is freed after the new one is in place)
    std::unique_ptr<IncrementalCholesky> old = std::exchange(chol, std::move(r.chol));
    chol->set_threads(detail::factor_threads(o.threads));  // (the worker's was one fewer)
    x0 = std::move(r.x0);
    delta_valid = false;
    fill_after_order = factor_nonzeros();
    ++stats.reorders;
    if (r.relinearised) ++stats.relinearisations;
    stats.seconds_aside += r.seconds;
    adopted = r.relinearised ? AdoptedFactor::kRelinearised : AdoptedFactor::kReordered;
  }

  // Drops a refactorisation being built aside (waiting for its build to end).
  void cancel_aside() {
    aside.reset();
    wanted = Wanted::kNothing;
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

  // Refactors at x0 from scratch (recursive_detail::factor_terms), in the step.
  Status refactor() {
    Timer t(stats.seconds_refactor);
    if (!chol) {
      chol = IncrementalCholesky::make(bs);
      chol->set_threads(detail::factor_threads(o.threads));
    }
    delta_valid = false;
    const Status s = recursive_detail::factor_terms<Pose>(
        *chol, [&](const auto& fn) { for (const auto& f : factors) fn(f); }, x0, block, blocks,
        linear());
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

  // The factor has grown past reorder_fill_ratio times its size after the last ordering.
  bool fill_grown() const {
    return factor_nonzeros() > o.reorder_fill_ratio * fill_after_order + 1000.0;
  }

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

  // Moves the linearisation point of the frames whose step exceeds a tenth of the threshold,
  // and only theirs, to their estimate, and recomputes the part of the factor their terms
  // reach, in the current order (IncrementalCholesky::begin_part: iSAM2's fluid
  // re-linearisation on one factor); the other frames keep their linearisation point and their
  // step. Where the part would cost more than half the factor's products in its order, the map
  // is large (its refactorisations built aside) or its factor was built by updates alone (its
  // normal equations did not factor), every frame moves and the factor is rebuilt in a fresh
  // order (relinearise_once). A part that fails is refactored whole, where a failure
  // is reported.
  // (a tenth: moving only the frames past the threshold itself, as iSAM2 does, left intel's
  // online chi2 at 45.03 against 45.0047 and M3500's at 152)
  static constexpr double kPartOfFactor = 0.5;
  static constexpr double kMovedShare = 0.1;
  Status relinearise_moved(bool& reordered) {
    ensure_delta();
    const int nf = net.frame_count();
    std::vector<char> moved(nf, 0);
    bool any = false;
    for (FrameId f = 0; f < nf; ++f)
      if (block[f] >= 0 && !(largest_of(step_of(f)) <= kMovedShare * o.relinearise_threshold))
        moved[f] = any = true;
    if (!any) return {};
    if (checkpoint && !checkpoint->x0) checkpoint->x0 = x0;
    std::vector<int> seeds;
    for (const auto& f : factors)
      if (moved[f.i] || moved[f.j])
        for (FrameId u : {f.i, f.j})
          if (block[u] >= 0) seeds.push_back(block[u]);
    if (large || chol->built_by_updates() ||
        chol->part_products(seeds) > kPartOfFactor * chol->products()) {
      reordered = true;
      return relinearise_once();
    }
    for (FrameId f = 0; f < nf; ++f)
      if (moved[f]) x0[f] = current(f);
    delta_valid = false;
    ++stats.relinearisations;
    {
      Timer t(stats.seconds_refactor);
      std::vector<char> in_part(blocks, 0);
      for (int b : chol->begin_part(seeds)) in_part[b] = 1;
      VectorXd e;
      MatrixXd Ji, Jj;
      for (const auto& f : factors) {
        const int bi = block[f.i], bj = block[f.j];
        if (!((bi >= 0 && in_part[bi]) || (bj >= 0 && in_part[bj]))) continue;
        linearise(f, x0, e, Ji, Jj);
        chol->add_term(bi, bj, Ji, Jj, f.W, e);
      }
      if (chol->factorize_part()) {
        ++stats.partial_relinearisations;
        return {};
      }
    }
    reordered = true;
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
  // map) after every relinearise_interval-th — and after every kNearLook-th while the last look
  // found it past half the threshold. Before then, an AT whose frames' step exceeds kEarly
  // times the threshold (a loop closure pulling the map; an odometry AT after it, while the one
  // re-linearisation a step allows has not yet brought the step down) re-linearises at once.
  // (every AT: intel in frame order spent a third of its replay solving the whole map, 0.042 s;
  // every 5th: the same re-linearisations, the same online χ² on intel, M3500 and
  // manhattanOlson3500, and intel 0.13 -> 0.097 s; every 25th, once loop closures re-linearise
  // at once (kEarly): the same again, and intel 0.075 -> 0.069 s; every 50th, M3500 re-linearised
  // 121 times, not 123, and intel was no faster)
  // (kEarly, frame order, in the step: without it M3500 and manhattanOlson3500 ended 138.071
  // and 146.077 online; at 3, 137.925 and 146.079 (optimum 137.913, 146.077; iSAM2 138.03 and
  // 146.23); at 2 the same, but sphere2500 re-linearised 152 times, not 59; at 5, M3500 138.071)
  static constexpr int kNearLook = 25;
  static constexpr double kEarly = 3.0;
  Status settle(StepReport& rep) {
    rep.adopted = std::exchange(adopted, AdoptedFactor::kNone);
    ++steps_since_relinearisation;
    ++steps_since_full_check;
    // While a refactorisation is built aside, the steps go on with the current factor and
    // nothing more is asked of it, unless they outrun the build: loop closures arriving faster
    // than builds end (a log that lists them after all its odometry) move the estimate far
    // from the linearisation point (torus3D: an online χ² 10,000 times the optimum's, and
    // updates of a factor ordered before them costing 30 s on city10000). Once the newest AT's
    // frames have moved past aside_step_limit, the build is dropped and the step re-linearises,
    // as a small map's would.
    bool in_step = false;
    if (aside) {
      const bool strayed = o.aside_step_limit > 0 && !linear() &&
                           steps_since_relinearisation >= o.relinearise_interval &&
                           !(newest_step() <= o.aside_step_limit * o.relinearise_threshold);
      if (!strayed) return {};
      cancel_aside();
      ++stats.asides_dropped;
      in_step = true;
    }
    // A large map: every relinearise_interval ATs its step is looked at aside (a refactorisation
    // in a fresh order, re-linearised where the step exceeds the threshold), and when its
    // factor has grown, it is reordered aside.
    const bool due = steps_since_relinearisation >= o.relinearise_interval;
    if (!in_step && use_aside()) {
      if (!linear() && due) {
        wanted = Wanted::kLook;
        steps_since_relinearisation = 0;
      } else if (fill_grown()) {
        wanted = Wanted::kReorder;
      }
      return {};
    }
    // (the step at the newest AT's frames, a path solve: looked at after every AT)
    const double newest = linear() ? 0.0 : newest_step();
    if (!linear() && (due || !(newest <= kEarly * o.relinearise_threshold))) {
      bool full = due && (steps_since_full_check >= o.relinearise_interval ||
                  (last_full_step > 0.5 * o.relinearise_threshold &&
                   steps_since_full_check >= kNearLook));
      for (;;) {
        if (full) steps_since_full_check = 0;
        const double step = full ? largest_step() : newest;
        if (full) last_full_step = step;
        if (!std::isfinite(step)) return Error{"the recursive estimate is not finite"};
        if (step <= o.relinearise_threshold || rep.relinearisations >= o.max_relinearisations)
          break;
        if (Status s = relinearise_moved(rep.reordered); !s) return s;
        ++rep.relinearisations;
        steps_since_relinearisation = 0;
        full = true;  // after a re-linearisation, the whole step is at hand
      }
    }
    if (!rep.reordered && fill_grown()) {
      if (Status s = refactor(); !s) return s;
      rep.reordered = true;
    }
    if (rep.reordered) aside_failed = false;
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

  Status term_update(const Factor<Pose>& f, bool check) {
    return recursive_detail::term_update(*chol, f, x0, block, linear(), check);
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
