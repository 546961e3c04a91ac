#include "atnet/graph/marginals.hpp"

#include <stdexcept>

#include <algorithm>
#include <chrono>
#include <limits>
#include <numeric>
#include <optional>
#include <stdexcept>

#include "atnet/covariance.hpp"
#include "path_solve.hpp"
#include "problem.hpp"

namespace atnet::graph {

template <class Pose>
struct Marginals<Pose>::Impl {
  static constexpr int B = Pose::kDof;
  // The system's block size: B, or only the translations (2 or 3) in a network without angular
  // error, where the rotations are exact and their covariance is zero.
  int bs = B;
  std::vector<Pose> poses;
  std::vector<int> block;      // per frame, −1 for reference frames
  std::vector<int> component;  // per frame
  std::vector<std::string> names;
  // The factor of P H Pᵀ = L Lᵀ, columns sorted by row, diagonal first.
  int n = 0;
  std::vector<int> p, i;
  std::vector<double> x;
  std::vector<int> perm, pinv;  // scalar row r of H is row pinv[r] of the factor
  std::vector<int> parent;      // elimination tree
  // Takahashi: Z = (L Lᵀ)⁻¹ on L's pattern (same layout as x); computed on first use.
  mutable std::vector<double> z;
  mutable std::vector<Covariance> frame_cov;
  mutable std::vector<double> work;  // dense scratch, kept zero between uses
  mutable std::vector<char> mark;
  mutable std::vector<double> wide;
  mutable Timings timings;

  // Z(r, c) for r, c on the pattern (r ≥ c after swapping); NaN if off the pattern.
  double z_at(int r, int c) const {
    if (r < c) std::swap(r, c);
    const auto b = i.begin() + p[c], e = i.begin() + p[c + 1];
    const auto it = std::lower_bound(b, e, r);
    if (it == e || *it != r) return std::numeric_limits<double>::quiet_NaN();
    return z[it - i.begin()];
  }

  // The Takahashi recursion Z = (L Lᵀ)⁻¹ on L's pattern, one supernode at a time. For a
  // supernode of columns J whose rows below are R (a clique of the filled graph, so Z_RR is on
  // the pattern and already known): Y = L_RJ L_JJ⁻¹, Z_RJ = −Z_RR Y,
  // Z_JJ = (L_JJ L_JJᵀ)⁻¹ − Z_RJᵀ Y — dense products instead of scalar walks.
  void takahashi() const {
    z.assign(x.size(), 0.0);
    // Supernodes: j+1 joins j's when it is j's parent and their patterns nest exactly.
    std::vector<int> start;
    for (int j = 0; j < n; ++j) {
      const bool joins = j > 0 && parent[j - 1] == j && p[j] - p[j - 1] == p[j + 1] - p[j] + 1 &&
                         j - start.back() < 128;
      if (!joins) start.push_back(j);
    }
    start.push_back(n);
    std::vector<int> pos(n, -1);
    for (int sn = static_cast<int>(start.size()) - 2; sn >= 0; --sn) {
      const int f = start[sn], l = start[sn + 1], w = l - f;
      const int last = l - 1;
      // R: the rows of the last column below its diagonal.
      const int r0 = p[last] + 1, r = p[last + 1] - r0;
      for (int t = 0; t < r; ++t) pos[i[r0 + t]] = t;
      Eigen::MatrixXd LJ = Eigen::MatrixXd::Zero(w, w), LR(r, w);
      for (int c = 0; c < w; ++c) {
        const int col = f + c;
        for (int q = p[col]; q < p[col] + (w - c); ++q) LJ(i[q] - f, c) = x[q];
        for (int t = 0; t < r; ++t) LR(t, c) = x[p[col] + (w - c) + t];
      }
      Eigen::MatrixXd ZRR(r, r);
      for (int t = 0; t < r; ++t) {  // column R[t] of Z holds every later row of R
        const int k = i[r0 + t];
        for (int q = p[k]; q < p[k + 1]; ++q) {
          const int u = pos[i[q]];
          if (u >= 0 && i[q] >= k) ZRR(u, t) = ZRR(t, u) = z[q];
        }
      }
      const Eigen::MatrixXd inv =
          LJ.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(w, w));  // LJ⁻¹
      Eigen::MatrixXd ZJJ = inv.transpose() * inv;
      Eigen::MatrixXd ZRJ(r, w);
      if (r > 0) {  // (the root supernodes have no rows below; Eigen is not given empty products)
        // Y = LR LJ⁻¹  ⇔  Yᵀ = LJ⁻ᵀ LRᵀ (an upper-triangular solve with LJᵀ).
        const Eigen::MatrixXd LJT = LJ.transpose();
        const Eigen::MatrixXd Y =
            LJT.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd(LR.transpose())).transpose();
        ZRJ.noalias() = -ZRR * Y;
        ZJJ.noalias() -= ZRJ.transpose() * Y;
      }
      for (int c = 0; c < w; ++c) {
        const int col = f + c;
        for (int q = p[col]; q < p[col] + (w - c); ++q) z[q] = ZJJ(i[q] - f, c);
        for (int t = 0; t < r; ++t) z[p[col] + (w - c) + t] = ZRJ(t, c);
      }
      for (int t = 0; t < r; ++t) pos[i[r0 + t]] = -1;
    }
    frame_cov.assign(block.size(), Covariance::Zero());
    for (std::size_t f = 0; f < block.size(); ++f) {
      if (block[f] < 0) continue;
      for (int a = 0; a < bs; ++a)
        for (int b = 0; b < bs; ++b)
          frame_cov[f](a, b) = z_at(pinv[bs * block[f] + a], pinv[bs * block[f] + b]);
    }
  }

  // y = L⁻¹ e_k (k a factor row): nonzeros along the elimination-tree path from k.
  struct Sparse {
    std::vector<int> idx;
    std::vector<double> val;
  };
  Sparse solve_unit(int k) const {
    Sparse y;
    for (int j = k; j != -1; j = parent[j]) y.idx.push_back(j);
    for (int j : y.idx) work[j] = 0.0;
    work[k] = 1.0;
    for (int j : y.idx) {
      const double v = work[j] / x[p[j]];
      work[j] = v;
      for (int q = p[j] + 1; q < p[j + 1]; ++q) work[i[q]] -= x[q] * v;
    }
    y.val.reserve(y.idx.size());
    for (int j : y.idx) {
      y.val.push_back(work[j]);
      work[j] = 0.0;
    }
    return y;
  }
  using Cache = std::unordered_map<FrameId, std::vector<Sparse>>;

  // E[δu δvᵀ]: from Z where the pair is on the pattern, else from the sparse solves.
  Cross block_cov(FrameId u, FrameId v, Cache& cache) const {
    Cross C = Cross::Zero();
    const int bu = block[u], bv = block[v];
    if (bu < 0 || bv < 0) return C;
    if (!z.empty()) {
      bool on = true;
      for (int r = 0; r < bs && on; ++r)
        for (int c = 0; c < bs && on; ++c) {
          const double val = z_at(pinv[bs * bu + r], pinv[bs * bv + c]);
          if (std::isnan(val))
            on = false;
          else
            C(r, c) = val;
        }
      if (on) return C;
    }
    auto columns = [&](FrameId f) -> const std::vector<Sparse>& {
      auto it = cache.find(f);
      if (it != cache.end()) return it->second;
      return cache.emplace(f, solve_frame(f)).first->second;
    };
    const auto& yu = columns(u);
    const auto& yv = columns(v);
    for (int r = 0; r < bs; ++r)
      for (int c = 0; c < bs; ++c) C(r, c) = dot(yu[r], yv[c]);
    return C;
  }

  // y_r = L⁻¹ e_{k_r} for the bs scalar columns of a frame at once: one pass over the union of
  // their elimination-tree paths, every column of L read once for all right-hand sides
  // (path_solve.hpp).
  std::vector<Sparse> solve_frame(FrameId f) const {
    std::vector<int> starts(bs);
    for (int r = 0; r < bs; ++r) starts[r] = pinv[bs * block[f] + r];
    const detail::FactorColumns L{n, p.data(), i.data(), x.data()};
    const std::vector<int> path = detail::etree_paths(L, starts, mark);
    detail::forward_paths(L, starts, path, wide);
    std::vector<Sparse> ys(bs);
    for (int r = 0; r < bs; ++r) {
      ys[r].idx = path;
      ys[r].val.resize(path.size());
    }
    for (std::size_t t = 0; t < path.size(); ++t) {
      double* wj = &wide[static_cast<std::size_t>(bs) * path[t]];
      for (int r = 0; r < bs; ++r) {
        ys[r].val[t] = wj[r];
        wj[r] = 0.0;
      }
    }
    return ys;
  }

  static double dot(const Sparse& a, const Sparse& b) {
    // Both index lists are increasing paths to the root; they merge once they meet.
    double s = 0.0;
    std::size_t u = 0, v = 0;
    while (u < a.idx.size() && v < b.idx.size()) {
      if (a.idx[u] == b.idx[v])
        s += a.val[u++] * b.val[v++];
      else if (a.idx[u] < b.idx[v])
        ++u;
      else
        ++v;
    }
    return s;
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
  auto singular_at = [&](const BlockCholesky& chol) {
    return Error{"the information matrix is singular at frame '" +
                 detail::frame_of_block(net, ix, chol.failed_block()) +
                 "': its pose is not determined by the ATs"};
  };
  constexpr int kT = B == 3 ? 2 : 3;
  std::optional<detail::NormalEquations<Pose>> ne;
  std::optional<detail::LinearSystem<kT>> lin;
  if (ix.free > 0) {
    BlockCholesky* chol = nullptr;
    auto t0 = std::chrono::steady_clock::now();
    auto lap = [&t0]() {
      const auto t1 = std::chrono::steady_clock::now();
      const double s = std::chrono::duration<double>(t1 - t0).count();
      t0 = t1;
      return s;
    };
    if (w->rotations_exact) {
      impl->bs = kT;
      lin.emplace(ix.free, detail::block_pairs(net, ix));
      detail::build_translation_system(net, ix, detail::translation_information(net, w.value()),
                                       est.poses, *lin);
      chol = &lin->chol_;
    } else {
      ne.emplace(net, ix, w.value());
      ne->linearise(est.poses, options.loss, options.loss_scale);
      chol = &ne->chol;
    }
    impl->timings.linearise = lap();
    if (Status s = chol->factorize(); !s) return singular_at(*chol);
    impl->timings.factorize = lap();
    impl->timings.factor_nonzeros = chol->factor_nonzeros();
    const auto F = chol->simplicial_factor();
    impl->timings.to_simplicial = lap();
    impl->n = F.n;
    impl->p.assign(F.p, F.p + F.n + 1);
    impl->i.assign(F.i, F.i + impl->p.back());
    impl->x.assign(F.x, F.x + impl->p.back());
    for (int c = 0; c < F.n; ++c) {  // sort each column by row (diagonal first)
      std::vector<std::pair<int, double>> col;
      for (int q = impl->p[c]; q < impl->p[c + 1]; ++q) col.push_back({impl->i[q], impl->x[q]});
      if (std::is_sorted(col.begin(), col.end())) continue;
      std::sort(col.begin(), col.end());
      for (std::size_t q = 0; q < col.size(); ++q) {
        impl->i[impl->p[c] + q] = col[q].first;
        impl->x[impl->p[c] + q] = col[q].second;
      }
    }
    impl->perm.assign(F.perm, F.perm + F.n);
    impl->pinv.assign(F.n, 0);
    for (int k = 0; k < F.n; ++k) impl->pinv[impl->perm[k]] = k;
    impl->parent.assign(F.n, -1);
    for (int c = 0; c < F.n; ++c)
      if (impl->p[c + 1] - impl->p[c] > 1) impl->parent[c] = impl->i[impl->p[c] + 1];
    impl->work.assign(F.n, 0.0);
    impl->mark.assign(F.n, 0);
  }
  return Marginals(std::move(impl));
}

template <class Pose>
typename Marginals<Pose>::Timings Marginals<Pose>::timings() const {
  return impl_->timings;
}

template <class Pose>
bool Marginals<Pose>::has_inverse_subset() const {
  return !impl_->z.empty() || impl_->n == 0;
}

template <class Pose>
const std::vector<typename Marginals<Pose>::Covariance>& Marginals<Pose>::all_covariances() const {
  if (impl_->frame_cov.empty()) {
    if (impl_->n > 0) {
      const auto t0 = std::chrono::steady_clock::now();
      impl_->takahashi();
      impl_->timings.inverse_subset =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    } else {
      impl_->frame_cov.assign(impl_->block.size(), Covariance::Zero());
    }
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
  typename Impl::Cache cache;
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
  typename Impl::Cache cache;  // each frame's solves, shared by all pairs
  std::vector<Expected<ApproxTransform<Pose>>> out;
  out.reserve(pairs.size());
  for (auto [a, b] : pairs) {
    if (a < 0 || a >= nf || b < 0 || b >= nf) {
      out.push_back(Error{"relative: frame id out of range"});
      continue;
    }
    if (m.component[a] != m.component[b]) {
      out.push_back(Error{"frames '" + m.names[a] + "' and '" + m.names[b] +
                          "' are in different components: no chain of ATs relates them"});
      continue;
    }
    ApproxTransform<Pose> r = detail::relative_from_joint(
        m.poses[a], m.poses[b], m.block_cov(a, a, cache), m.block_cov(a, b, cache),
        m.block_cov(b, b, cache));
    out.push_back(finite_or_error(std::move(r), "forming the AT of '" + m.names[b] +
                                                    "' relative to '" + m.names[a] + "'"));
  }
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
