#include "atnet/graph/uncertainty/marginals.hpp"

#include <algorithm>
#include <chrono>
#include <mutex>
#include <pthread.h>

#include <shared_mutex>
#include <stdexcept>

#include "atnet/covariance.hpp"
#include "factor/factor_inverse.hpp"
#include "batch/problem.hpp"

namespace atnet::graph {

namespace {

// A reader-writer lock that lets a waiting writer in before new readers (glibc's default, which
// std::shared_mutex uses, lets a stream of overlapping readers hold a writer off for ever: the
// map service's first whole-map question under a load of pair queries never came back).
class WriterFirstLock {
 public:
  WriterFirstLock() {
#if defined(__GLIBC__)
    pthread_rwlockattr_t a;
    pthread_rwlockattr_init(&a);
    pthread_rwlockattr_setkind_np(&a, PTHREAD_RWLOCK_PREFER_WRITER_NONRECURSIVE_NP);
    pthread_rwlock_init(&lock_, &a);
    pthread_rwlockattr_destroy(&a);
#else
    pthread_rwlock_init(&lock_, nullptr);
#endif
  }
  ~WriterFirstLock() { pthread_rwlock_destroy(&lock_); }
  WriterFirstLock(const WriterFirstLock&) = delete;
  WriterFirstLock& operator=(const WriterFirstLock&) = delete;
  void lock() { pthread_rwlock_wrlock(&lock_); }
  void unlock() { pthread_rwlock_unlock(&lock_); }
  void lock_shared() { pthread_rwlock_rdlock(&lock_); }
  void unlock_shared() { pthread_rwlock_unlock(&lock_); }

 private:
  pthread_rwlock_t lock_;
};

}  // namespace

template <class Pose>
struct Marginals<Pose>::Impl {
  static constexpr int B = Pose::kDof;
  std::vector<Pose> poses;
  std::vector<int> block;      // per frame, −1 for reference frames
  std::vector<int> component;  // per frame
  std::vector<std::string> names;
  // H's factor and the blocks of H⁻¹ from it; null without free frames. Its block size is B,
  // or only the translations' (2 or 3) in a network without angular error, where the rotations
  // are exact and their covariance is zero.
  std::unique_ptr<detail::FactorInverse> inverse;
  // Filled on first use by all_covariances(), under `subset` held exclusively; the queries
  // hold it shared (they read the inverse subset once it is there).
  mutable std::vector<Covariance> frame_cov;
  mutable Timings timings;
  mutable WriterFirstLock subset;
  // Caches of solves whose scratch (a block row per frame, zero between solves) is kept for the
  // next call rather than allocated and zeroed per call (720 KB on city10000, fresh pages each
  // time; measured, bench/serve_bench: 8,250 → 8,940 pairs/s served on city10000). One per
  // concurrent caller, handed out under `pool_lock`.
  mutable std::mutex pool_lock;
  mutable std::vector<std::unique_ptr<detail::FactorInverse::Cache>> pool;

  std::unique_ptr<detail::FactorInverse::Cache> take_cache() const {
    std::lock_guard lock(pool_lock);
    if (pool.empty()) return std::make_unique<detail::FactorInverse::Cache>();
    auto c = std::move(pool.back());
    pool.pop_back();
    return c;
  }
  void give_back(std::unique_ptr<detail::FactorInverse::Cache> c) const {
    c->solved.clear();
    std::lock_guard lock(pool_lock);
    pool.push_back(std::move(c));
  }

  // E[δu δvᵀ], the translations' block alone (the rest zero) in a network without angular error.
  Cross block_cov(FrameId u, FrameId v, detail::FactorInverse::Cache& cache) const {
    Cross C = Cross::Zero();
    const int bu = block[u], bv = block[v];
    if (bu < 0 || bv < 0) return C;
    const int bs = inverse->block_size();
    C.topLeftCorner(bs, bs) = inverse->block(bu, bv, cache);
    return C;
  }
};

template <class Pose>
Marginals<Pose>::Marginals(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
template <class Pose>
Marginals<Pose>::Marginals(Marginals&&) noexcept = default;
template <class Pose>
Marginals<Pose>& Marginals<Pose>::operator=(Marginals&&) noexcept = default;
template <class Pose>
Marginals<Pose>::~Marginals() = default;

template <class Pose>
Expected<Marginals<Pose>> Marginals<Pose>::compute(const Network<Pose>& net,
                                                   const Estimate<Pose>& est,
                                                   const EstimateOptions& options) {
  constexpr int B = Pose::kDof;
  auto w = detail::weights_of(net);
  if (!w) return w.error();
  if (!w->rotations_exact) {
    for (AtId k = 0; k < net.at_count(); ++k) {
      if (!w->regular[k]) {
        return Error{"AT '" + net.at(k).name +
                     "' has a singular covariance: its information is "
                     "infinite (use the reducer for networks with exactly known components)"};
      }
    }
  }
  if (static_cast<int>(est.poses.size()) != net.frame_count()) {
    return Error{"the estimate does not belong to this network"};
  }
  auto impl = std::make_unique<Impl>();
  const detail::Index ix = detail::index_frames(net.frame_count(), est.reference);
  impl->poses = est.poses;
  impl->block = ix.block;
  impl->component = net.components().of_frame;
  for (const auto& f : net.frames()) impl->names.push_back(f.name);
  if (ix.free > 0) {
    auto t0 = std::chrono::steady_clock::now();
    auto lap = [&t0]() {
      const auto t1 = std::chrono::steady_clock::now();
      const double s = std::chrono::duration<double>(t1 - t0).count();
      t0 = t1;
      return s;
    };
    const auto pattern = BlockPattern::analyse(ix.free, detail::block_pairs(net, ix));
    // Assembles H into a factor of K-blocks, factors it and hands it to the inverse.
    auto factor = [&](auto& chol, auto assemble) -> Status {
      assemble();
      impl->timings.linearise = lap();
      chol.set_threads(detail::factor_threads(options.threads));
      if (Status s = chol.factorize(); !s) {
        return Error{"the information matrix is singular at frame '" +
                     detail::frame_of_block(net, ix, chol.failed_block()) +
                     "': its pose is not determined by the ATs"};
      }
      impl->timings.factorize = lap();
      impl->inverse = detail::FactorInverse::of(std::move(chol));
      impl->timings.factor_nonzeros = impl->inverse->factor_nonzeros();
      return {};
    };
    Status st;
    if (w->rotations_exact) {
      constexpr int kT = B == 3 ? 2 : 3;
      detail::LinearSystem<kT> lin(ix.free, pattern);
      st = factor(lin.chol_, [&] {
        detail::build_translation_system(
            net, ix, detail::translation_information(net, w.value()), est.poses, lin);
      });
    } else {
      detail::NormalEquations<Pose> ne(net, ix, w.value(), pattern);
      st = factor(ne.chol, [&] { ne.linearise(est.poses, options.loss, options.loss_scale); });
    }
    if (!st) return Error{st.message()};
  }
  return Marginals(std::move(impl));
}

template <class Pose>
typename Marginals<Pose>::Timings Marginals<Pose>::timings() const {
  std::shared_lock lock(impl_->subset);
  return impl_->timings;
}

template <class Pose>
bool Marginals<Pose>::has_inverse_subset() const {
  std::shared_lock lock(impl_->subset);
  return !impl_->inverse || impl_->inverse->has_subset();
}

template <class Pose>
const std::vector<typename Marginals<Pose>::Covariance>& Marginals<Pose>::all_covariances() const {
  Impl& m = *impl_;
  {
    std::shared_lock lock(m.subset);
    if (!m.frame_cov.empty()) return m.frame_cov;
  }
  std::unique_lock lock(m.subset);
  if (m.frame_cov.empty()) {
    // (computed aside and assigned at the end: a throw on the way leaves none, not zeros)
    std::vector<Covariance> covs(m.block.size(), Covariance::Zero());
    if (m.inverse) {
      const auto t0 = std::chrono::steady_clock::now();
      m.inverse->compute_subset();
      detail::FactorInverse::Cache unused;  // (every diagonal block is in the subset)
      for (FrameId f = 0; f < static_cast<FrameId>(m.block.size()); ++f)
        covs[f] = m.block_cov(f, f, unused);
      m.timings.inverse_subset =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
    m.frame_cov = std::move(covs);
  }
  return impl_->frame_cov;
}

template <class Pose>
typename Marginals<Pose>::Covariance Marginals<Pose>::covariance(FrameId f) const {
  return cross_covariance(f, f);
}

template <class Pose>
typename Marginals<Pose>::Cross Marginals<Pose>::cross_covariance(FrameId a, FrameId b) const {
  const int nf = static_cast<int>(impl_->block.size());
  if (a < 0 || a >= nf || b < 0 || b >= nf) {
    throw std::out_of_range("Marginals: frame id " + std::to_string(a < 0 || a >= nf ? a : b) +
                            " out of range (" + std::to_string(nf) + " frames)");
  }
  detail::FactorInverse::Cache cache;
  std::shared_lock lock(impl_->subset);
  return impl_->block_cov(a, b, cache);
}

template <class Pose>
Expected<ApproxTransform<Pose>> Marginals<Pose>::relative(FrameId a, FrameId b) const {
  auto r = relative(std::vector<std::pair<FrameId, FrameId>>{{a, b}});
  return std::move(r.front());
}

template <class Pose>
std::vector<Expected<ApproxTransform<Pose>>> Marginals<Pose>::relative(
    const std::vector<std::pair<FrameId, FrameId>>& pairs) const {
  const Impl& m = *impl_;
  const int nf = static_cast<int>(m.block.size());
  auto owned = m.take_cache();  // each frame's solves, shared by all pairs
  detail::FactorInverse::Cache& cache = *owned;
  std::shared_lock lock(m.subset);
  std::vector<Expected<ApproxTransform<Pose>>> out;
  out.reserve(pairs.size());
  for (auto [a, b] : pairs) {
    if (a < 0 || a >= nf || b < 0 || b >= nf) {
      out.emplace_back(Error{"relative: frame id out of range"});
      continue;
    }
    if (m.component[a] != m.component[b]) {
      out.emplace_back(Error{"frames '" + m.names[a] + "' and '" + m.names[b] +
                             "' are in different components: no chain of ATs relates them"});
      continue;
    }
    ApproxTransform<Pose> r = detail::relative_from_joint(
        m.poses[a], m.poses[b], m.block_cov(a, a, cache), m.block_cov(a, b, cache),
        m.block_cov(b, b, cache));
    out.emplace_back(finite_or_error(std::move(r), "forming the AT of '" + m.names[b] +
                                                       "' relative to '" + m.names[a] + "'"));
  }
  m.give_back(std::move(owned));
  return out;
}

template <class Pose>
Expected<std::vector<FrameMarginal<Pose>>> frame_marginals(const Network<Pose>& net,
                                                           const Estimate<Pose>& est,
                                                           const Marginals<Pose>& m) {
  const auto& covs = m.all_covariances();
  std::vector<FrameMarginal<Pose>> out;
  out.reserve(net.frame_count());
  for (FrameId f = 0; f < net.frame_count(); ++f) {
    auto c = finite_or_error(ApproxTransform<Pose>{est.poses[f], covs[f]},
                             "forming the marginal of frame '" + net.frame(f).name + "'");
    if (!c) return c.error();
    out.push_back({net.frame(f).name, est.poses[f], covs[f]});
  }
  return out;
}

template <class Pose>
Expected<std::vector<FrameMarginal<Pose>>> frame_marginals(const Network<Pose>& net,
                                                           const Estimate<Pose>& est,
                                                           const EstimateOptions& o) {
  auto m = Marginals<Pose>::compute(net, est, o);
  if (!m) return m.error();
  return frame_marginals(net, est, m.value());
}

template Expected<std::vector<FrameMarginal<Pose2>>> frame_marginals(const Network<Pose2>&,
                                                                     const Estimate<Pose2>&,
                                                                     const EstimateOptions&);
template Expected<std::vector<FrameMarginal<Pose3>>> frame_marginals(const Network<Pose3>&,
                                                                     const Estimate<Pose3>&,
                                                                     const EstimateOptions&);

template Expected<std::vector<FrameMarginal<Pose2>>> frame_marginals(const Network<Pose2>&,
                                                                     const Estimate<Pose2>&,
                                                                     const Marginals<Pose2>&);
template Expected<std::vector<FrameMarginal<Pose3>>> frame_marginals(const Network<Pose3>&,
                                                                     const Estimate<Pose3>&,
                                                                     const Marginals<Pose3>&);

template class Marginals<Pose2>;
template class Marginals<Pose3>;

}  // namespace atnet::graph
