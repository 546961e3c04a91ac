// Internal to libgraph: the recursive estimator's refactorisation built aside (#29) — the
// factor of the terms so far at a new linearisation point (a re-linearisation) or in a fresh
// order (a reordering), built on a second thread while the steps go on with the current factor.
// The terms committed meanwhile are handed over in order and applied to it as updates, as they
// were to the current one, so that it holds every term when a step adopts it: no step waits for
// a refactorisation of the whole map. Included by recursive_engine.hpp only.
#pragma once

#include <Eigen/Core>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "atnet/expected.hpp"
#include "factor/incremental_cholesky.hpp"
#include "factor/ordering.hpp"
#include "recursive/recursive_models.hpp"

namespace atnet::graph::recursive_detail {

// H += Jᵀ W J and g += Jᵀ W e of term f at x0, as H + C Cᵀ and b + C z with C = Jᵀ U and
// z = −Uᵀ e (W = U Uᵀ).
template <class Pose>
Status term_update(IncrementalCholesky& chol, const detail::Factor<Pose>& f,
                   const std::vector<Pose>& x0, const std::vector<int>& block, bool linear,
                   bool check) {
  Eigen::VectorXd e;
  Eigen::MatrixXd Ji, Jj;
  detail::linearise(f, x0, linear, e, Ji, Jj);
  const int bi = block[f.i], bj = block[f.j];
  return chol.update(bi, bi >= 0 ? Eigen::MatrixXd(Ji.transpose() * f.U) : Eigen::MatrixXd(), bj,
                     bj >= 0 ? Eigen::MatrixXd(Jj.transpose() * f.U) : Eigen::MatrixXd(),
                     -f.U.transpose() * e, check);
}

// The factor of every term (each_term(fn) calls fn on each) at x0 from scratch: H and b
// assembled, the blocks ordered by AMD with the newest frame's last (the robot's queries and
// its next motion and loop closures touch it, and its path to the root of the elimination tree
// is then short), factored. Normal equations too ill-conditioned to factor where the terms
// themselves are not (the updates took them) are factored from the terms, as the updates do.
// An Error with chol.failed_block() ≥ 0 names a pivot that is not positive definite.
template <class Pose, class EachTerm>
Status factor_terms(IncrementalCholesky& chol, const EachTerm& each_term,
                    const std::vector<Pose>& x0, const std::vector<int>& block, int blocks,
                    bool linear) {
  using Term = detail::Factor<Pose>;
  std::vector<std::pair<int, int>> pairs;
  each_term([&](const Term& f) {
    const int a = block[f.i], b = block[f.j];
    if (a >= 0 && b >= 0 && a != b) pairs.push_back({a, b});
  });
  std::vector<int> last;
  if (blocks > 1) last.push_back(blocks - 1);
  const std::vector<int> order = amd_order(blocks, pairs, last);
  chol.begin(blocks, pairs, order);
  Eigen::VectorXd e;
  Eigen::MatrixXd Ji, Jj;
  each_term([&](const Term& f) {
    detail::linearise(f, x0, linear, e, Ji, Jj);
    chol.add_term(block[f.i], block[f.j], Ji, Jj, f.W, e);
  });
  Status s = chol.factorize();
  if (!s && chol.failed_block() >= 0) {
    chol.begin_by_updates(blocks, order);
    s = {};
    each_term([&](const Term& f) {
      if (s) s = term_update(chol, f, x0, block, linear, false);
    });
    if (s) s = chol.check_pivots();
  }
  return s;
}

template <class Pose>
class AsideFactor {
 public:
  using Term = detail::Factor<Pose>;

  // What the build reads, its own copies but for the terms (committed terms are never changed
  // or moved: the estimator keeps them in a deque, and outlives this).
  struct Start {
    std::vector<const Term*> terms;
    std::vector<Pose> x0;    // the linearisation point, per frame
    std::vector<int> block;  // per frame, −1 for the reference
    int blocks = 0;
    int block_size = 3;
    int threads = 1;
    bool linear = false;
    // ≥ 0: the estimate x0 ⊞ δ of the factor built at x0 is looked at, and where some frame's
    // step δ exceeds this, the factor is built again at x0 ⊞ δ (a re-linearisation); below
    // zero, a reordering only.
    double check_threshold = -1.0;
    double wait_ms = 0.0;  // pace(): the most a step waits for the build
  };

  struct Result {
    std::unique_ptr<IncrementalCholesky> chol;
    std::vector<Pose> x0;
    Status status;
    bool relinearised = false;
    double seconds = 0.0;  // the build and the hand-overs, on the second thread
  };

  explicit AsideFactor(Start start) : s_(std::move(start)) {
    worker_ = std::thread([this] { run(); });
  }
  ~AsideFactor() { (void)take(); }
  AsideFactor(const AsideFactor&) = delete;
  AsideFactor& operator=(const AsideFactor&) = delete;

  // A term committed after the start; `new_frame` ≥ 0 when it brought that frame (the next
  // one: its block is the next block), linearised at `x0_new`.
  void hand_over(const Term* f, FrameId new_frame, const Pose& x0_new) {
    {
      std::lock_guard<std::mutex> lock(m_);
      queue_.push_back({f, new_frame, x0_new});
    }
    cv_.notify_one();
  }

  // While the build goes on, waits for it for at most Start::wait_ms (a replay faster than real
  // time then lags fewer steps behind). Once built, waits until the worker has applied kGain
  // terms more than were handed over since the last pace(), for at most kPaceLimit: the caller,
  // handing over one term per step and pacing at the start of the next, lets the worker gain up
  // to kGain terms per step (the step's own work goes on beside it), so that it catches up in
  // about a third as many steps as terms came during the build, and no step waits longer than
  // the limit (an update on a long path of the factor aside can take a millisecond). No wait
  // while the worker keeps up by itself. After kPacesLimited steps without catching up, the
  // steps wait without a limit: the factor is adopted (and the map looked at again) in the end.
  void pace() {
    std::unique_lock<std::mutex> lock(m_);
    if (!built_) {
      if (s_.wait_ms > 0.0)
        done_cv_.wait_for(lock, std::chrono::duration<double, std::milli>(s_.wait_ms),
                          [&] { return built_; });
      return;
    }
    if (!status_) return;
    if (paces_++ > 0) {  // (the first since the build only counts)
      const std::size_t target =
          outstanding_at_pace_ > kGain ? outstanding_at_pace_ - kGain : 0;
      auto caught_up = [&] { return outstanding() <= target || !status_; };
      if (paces_ <= kPacesLimited) {
        done_cv_.wait_for(lock, kPaceLimit, caught_up);
      } else {  // a worker that never gains within the limit is waited for (liveness)
        done_cv_.wait(lock, caught_up);
      }
    }
    outstanding_at_pace_ = outstanding();
  }

  // Built and holding every term handed over, or failed: take() will not wait.
  bool ready() {
    std::lock_guard<std::mutex> lock(m_);
    return built_ && (outstanding() == 0 || !status_);
  }

  // Stops the worker (after its build, if that is still going) and gives what it made; the
  // terms not yet applied are dropped (the caller only takes a ready one, or discards it).
  Result take() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_one();
    if (worker_.joinable()) worker_.join();
    Result r;
    r.chol = std::move(chol_);
    r.x0 = std::move(s_.x0);
    r.status = status_;
    r.relinearised = relinearised_;
    r.seconds = seconds_;
    return r;
  }

 private:
  struct Item {
    const Term* f;
    FrameId new_frame;
    Pose x0;
  };

  // Terms handed over and not yet applied (the one being applied counted), under m_.
  std::size_t outstanding() const { return queue_.size() + (idle_ ? 0 : 1); }

  void run() {
    using Clock = std::chrono::steady_clock;
    auto since = [](Clock::time_point t) {
      return std::chrono::duration<double>(Clock::now() - t).count();
    };
    const auto t0 = Clock::now();
    Status s;
    try {
      chol_ = IncrementalCholesky::make(s_.block_size);
      chol_->set_threads(s_.threads);
      auto build = [&] {
        return factor_terms<Pose>(
            *chol_, [&](const auto& fn) { for (const Term* f : s_.terms) fn(*f); }, s_.x0,
            s_.block, s_.blocks, s_.linear);
      };
      s = build();
      if (s && s_.check_threshold >= 0.0 && !s_.linear) s = relinearise_if_needed(build);
    } catch (const std::exception& e) {
      s = Error{std::string("building the factor aside: ") + e.what()};
    }
    std::vector<const Term*>().swap(s_.terms);
    double busy = since(t0);  // (the build and the updates, not the waits between them)
    std::unique_lock<std::mutex> lock(m_);
    status_ = s;
    built_ = true;
    idle_ = true;
    done_cv_.notify_one();
    while (!stop_) {
      if (queue_.empty() || !status_) {
        idle_ = true;
        cv_.wait(lock, [&] { return stop_ || (!queue_.empty() && status_); });
        continue;
      }
      const Item it = queue_.front();
      queue_.pop_front();
      idle_ = false;
      lock.unlock();
      const auto t1 = Clock::now();
      Status u;
      try {
        u = apply(it);
      } catch (const std::exception& e) {
        u = Error{std::string("updating the factor aside: ") + e.what()};
      }
      busy += since(t1);
      lock.lock();
      if (!u) status_ = u;
      idle_ = true;
      done_cv_.notify_one();
    }
    idle_ = true;
    done_cv_.notify_one();
    seconds_ = busy;
  }

  // The step δ of the factor just built: where some frame's exceeds the threshold, x0 moves to
  // x0 ⊞ δ and the factor is built again there.
  template <class Build>
  Status relinearise_if_needed(const Build& build) {
    const Eigen::VectorXd d = chol_->solution();
    if (!d.allFinite()) return Error{"the recursive estimate is not finite"};
    if (d.size() == 0 || d.cwiseAbs().maxCoeff() <= s_.check_threshold) return {};
    const int bs = s_.block_size;
    for (std::size_t f = 0; f < s_.x0.size(); ++f) {
      const int b = s_.block[f];
      if (b >= 0) s_.x0[f] = plus(s_.x0[f], typename Pose::Tangent(d.segment(bs * b, bs)));
    }
    relinearised_ = true;
    return build();
  }

  Status apply(const Item& it) {
    if (it.new_frame >= 0) {
      if (it.new_frame != static_cast<FrameId>(s_.x0.size()))
        return Error{"a frame handed over aside out of order"};
      s_.x0.push_back(it.x0);
      s_.block.push_back(chol_->blocks());
      chol_->append_block();
    }
    return term_update(*chol_, *it.f, s_.x0, s_.block, s_.linear, true);
  }

  Start s_;  // (x0 and block grow with the hand-overs: the worker's until take())
  std::unique_ptr<IncrementalCholesky> chol_;
  std::mutex m_;
  std::condition_variable cv_, done_cv_;  // the worker waits on cv_, pace() on done_cv_
  std::deque<Item> queue_;  // under m_, as the flags and the count
  static constexpr std::size_t kGain = 3;  // terms the worker gains per pace() ...
  static constexpr std::chrono::microseconds kPaceLimit{250};  // ... waited for at most this,
  static constexpr int kPacesLimited = 2000;  // for this many steps (then without a limit)
  int paces_ = 0;  // since the build
  std::size_t outstanding_at_pace_ = 0;
  bool built_ = false, idle_ = false, stop_ = false;  // idle_: no term being applied
  Status status_;
  bool relinearised_ = false;  // (the worker's until take())
  double seconds_ = 0.0;
  std::thread worker_;  // last: started when everything above is in place
};

}  // namespace atnet::graph::recursive_detail
