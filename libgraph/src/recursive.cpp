#include "atnet/graph/recursive.hpp"

#include "atnet/polar.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "atnet/angle.hpp"
#include "atnet/covariance.hpp"
#include "atnet/graph/block_cholesky.hpp"
#include "atnet/graph/residual.hpp"
#include "problem.hpp"

namespace atnet::graph {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// One term of the least-squares problem: an AT (g2o's error, or in a map without angular error
// its translation part) or a polar sensing, with its information W = U Uᵀ.
template <class Pose>
struct Factor {
  bool polar = false;
  FrameId i = -1, j = -1;
  Pose z;      // AT
  VectorXd p;  // polar observation
  MatrixXd W, U;
};

// Polar differences: the angles (every component but the range) wrapped.
VectorXd polar_difference(const VectorXd& a, const VectorXd& b) {
  VectorXd d = a - b;
  for (int k = 1; k < d.size(); ++k) d(k) = wrap_angle(d(k));
  return d;
}


// A pose as a vector for reports: (x, y, θ) or (x, y, z, qx, qy, qz, qw).
VectorXd pose_vector(const Pose2& p) { return p.vector(); }
VectorXd pose_vector(const Pose3& p) {
  VectorXd v(7);
  v << p.t, p.q.coeffs();
  return v;
}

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

MatrixXd lower_cholesky(const MatrixXd& W) { return MatrixXd(W.llt().matrixL()); }

}  // namespace

template <class Pose>
struct RecursiveEstimator<Pose>::Impl {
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
  mutable std::vector<double> wide;
  mutable std::vector<char> mark;

  bool linear() const { return mode == 1; }

  // What add() changes, to put back if any of its steps fails: the counts of frames, ATs and
  // factors, the linearisation point (saved in full only when a re-linearisation moves it), the
  // blocks and the bookkeeping. The factor itself is then rebuilt from those.
  struct Checkpoint {
    int frames = 0, ats = 0, blocks = 0, capacity = 0, mode = -1, bs = B, steps = 0;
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

  // The union of the elimination-tree paths from the positions `starts` to the root, in
  // increasing order (the parent of column j is its first row below the diagonal).
  std::vector<int> etree_path(const BlockCholesky::LdlView& L,
                              const std::vector<int>& starts) const {
    if (mark.size() < static_cast<std::size_t>(L.n)) mark.assign(L.n, 0);
    std::vector<int> path;
    for (int k : starts)
      for (int j = k; j != -1 && !mark[j]; j = L.nz[j] > 1 ? L.i[L.p[j] + 1] : -1) {
        mark[j] = 1;
        path.push_back(j);
      }
    std::sort(path.begin(), path.end());
    for (int j : path) mark[j] = 0;
    return path;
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
    const std::vector<int> path = etree_path(L, starts);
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

  // e, ∂e/∂δi, ∂e/∂δj of a factor at poses xs (per frame).
  void linearise(const Factor<Pose>& f, const std::vector<Pose>& xs, VectorXd& e, MatrixXd& Ji,
                 MatrixXd& Jj) const {
    const Pose& xi = xs[f.i];
    const Pose& xj = xs[f.j];
    if (f.polar) {
      typename Pose::Jacobian Da, Db;
      const Pose d = between(xi, xj, &Da, &Db);
      MatrixXd H;
      const VectorXd h = polar_of(VectorXd(d.translation()), &H);
      e = polar_difference(h, f.p);
      Ji = H * Da.template topRows<kT>();
      Jj = H * Db.template topRows<kT>();
      return;
    }
    if (linear()) {
      using M = Eigen::Matrix<double, kT, kT>;
      const M Rz = f.z.rotation();
      const M A = Rz.transpose() * M(xi.rotation()).transpose();
      e = A * (xj.translation() - xi.translation()) - Rz.transpose() * f.z.translation();
      Ji = -A;
      Jj = A;
      return;
    }
    typename Pose::Jacobian A, C;
    e = measurement_error(f.z, xi, xj, &A, &C);
    Ji = A;
    Jj = C;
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

  std::string frame_of_block(int b) const {
    for (FrameId f = 0; f < net.frame_count(); ++f)
      if (block[f] == b) return net.frame(f).name;
    return "?";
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
      const int a = block[f.i], b = block[f.j];
      const MatrixXd WJi = f.W * Ji, WJj = f.W * Jj;
      if (a >= 0) {
        chol->add(chol->slot(a, a), Ji.transpose() * WJi);
        g.segment(bs * a, bs) += WJi.transpose() * e;
      }
      if (b >= 0) {
        chol->add(chol->slot(b, b), Jj.transpose() * WJj);
        g.segment(bs * b, bs) += WJj.transpose() * e;
      }
      if (a >= 0 && b >= 0) chol->add(chol->slot(a, b), Ji.transpose() * WJj);
    }
    for (int k = bs * blocks; k < bs * capacity; ++k) chol->add_diagonal(k, 1.0);
    if (Status s = chol->factorize(); !s) {
      return Error{"the information matrix is singular at frame '" +
                   frame_of_block(chol->failed_block()) +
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
    if (!rep.reordered && factor_nonzeros() > o.reorder_fill_ratio * fill_after_order + 1000.0) {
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
  // Σ_uv = Σ_k y_u[k] y_v[k] / D_k with y = L⁻¹ e at the rows' positions.
  MatrixXd joint_covariance(const std::vector<FrameId>& frames) const {
    const int nf = static_cast<int>(frames.size());
    MatrixXd S = MatrixXd::Zero(B * nf, B * nf);
    if (!chol) return S;
    const auto L = chol->ldl();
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
    const std::vector<int> path = etree_path(L, starts);
    if (wide.size() < static_cast<std::size_t>(m) * L.n)
      wide.assign(static_cast<std::size_t>(m) * L.n, 0.0);
    auto at = [&](int row) { return &wide[static_cast<std::size_t>(m) * row]; };
    for (int r = 0; r < m; ++r) at(starts[r])[r] = 1.0;
    MatrixXd acc = MatrixXd::Zero(m, m);
    for (int j : path) {
      double* wj = at(j);
      for (int q = L.p[j] + 1; q < L.p[j] + L.nz[j]; ++q) {
        double* wi = at(L.i[q]);
        const double l = L.x[q];
        for (int r = 0; r < m; ++r) wi[r] -= l * wj[r];
      }
      const double inv_d = 1.0 / L.x[L.p[j]];
      for (int r = 0; r < m; ++r)
        for (int c = 0; c <= r; ++c) acc(r, c) += wj[r] * wj[c] * inv_d;
    }
    for (int j : path) std::fill_n(at(j), m, 0.0);
    for (int r = 0; r < m; ++r)
      for (int c = 0; c <= r; ++c) S(owner[r], owner[c]) = S(owner[c], owner[r]) = acc(r, c);
    return S;
  }

  ApproxTransform<Pose> relative(FrameId a, FrameId b) const {
    typename Pose::Jacobian Ja, Jb;
    ApproxTransform<Pose> r;
    r.mean = between(current(a), current(b), &Ja, &Jb);
    const MatrixXd S = joint_covariance({a, b});
    MatrixXd J(B, 2 * B);
    J << Ja, Jb;
    r.cov = symmetrized(Covariance(J * S * J.transpose()));
    return r;
  }

  Status check_frame(FrameId f) const {
    if (f < 0 || f >= net.frame_count()) return Error{"frame id out of range"};
    return {};
  }
};

template <class Pose>
RecursiveEstimator<Pose>::RecursiveEstimator(RecursiveOptions options)
    : impl_(std::make_unique<Impl>()) {
  impl_->o = options;
}
template <class Pose>
RecursiveEstimator<Pose>::RecursiveEstimator(RecursiveEstimator&&) noexcept = default;
template <class Pose>
RecursiveEstimator<Pose>& RecursiveEstimator<Pose>::operator=(RecursiveEstimator&&) noexcept =
    default;
template <class Pose>
RecursiveEstimator<Pose>::~RecursiveEstimator() = default;

template <class Pose>
Expected<FrameId> RecursiveEstimator<Pose>::start(const std::string& reference, const Pose& pose) {
  Impl& m = *impl_;
  if (!is_finite(pose)) return Error{"the reference pose is not finite"};
  if (m.ref >= 0)
    return Error{"the map is already started (reference '" + m.net.frame(m.ref).name + "')"};
  auto f = m.net.add_frame(reference, pose);
  if (!f) return f.error();
  m.net.frames()[f.value()].fixed = true;
  m.ref = f.value();
  m.block.push_back(-1);
  m.x0.push_back(pose);
  return m.ref;
}

template <class Pose>
Expected<StepReport> RecursiveEstimator<Pose>::add(const std::string& name, const std::string& from,
                                                   const std::string& to,
                                                   const ApproxTransform<Pose>& at,
                                                   const std::optional<FileNoise<Pose>>& noise) {
  Impl& m = *impl_;
  constexpr int kT = Impl::kT, kR = Impl::kR;
  if (m.ref < 0) return Error{"the map has no reference frame yet (start() first)"};
  if (from == to) return Error{"AT '" + name + "' relates frame '" + from + "' to itself"};
  if (Status s = check_covariance(at.cov); !s) {
    return Error{"AT '" + name + "' (" + from + " -> " + to + "): " + s.message()};
  }
  if (!is_finite(at.mean)) {
    return Error{"AT '" + name + "' (" + from + " -> " + to +
                 "): the mean is not finite (or its quaternion is not unit)"};
  }
  const auto fi = m.net.find_frame(from), fj = m.net.find_frame(to);
  if (!fi && !fj) {
    return Error{"AT '" + name + "' relates two frames not in the map yet ('" + from + "', '" + to +
                 "'): the recursive estimator needs ATs in an order that reaches each "
                 "frame from a known one"};
  }
  Edge<Pose> edge;
  edge.name = name;
  edge.at = at;
  edge.file_noise = noise;
  const detail::EdgeWeight<Pose> w = detail::edge_weight(edge);
  const int mode = w.rotation_exact ? 1 : 0;
  if (m.mode >= 0 && mode != m.mode) {
    return Error{m.mode == 1 ? "AT '" + name + "' (" + from + " -> " + to +
                                   ") has angular error, but the map has none so far: a map is "
                                   "either without angular error (linear) or with it throughout"
                             : "AT '" + name + "' (" + from + " -> " + to +
                                   ") has an exactly known rotation, but the map has angular "
                                   "error: its information would be infinite"};
  }
  if (mode == 0 && !w.regular) {
    return Error{"AT '" + name + "' (" + from + " -> " + to +
                 ") has a singular covariance: the recursive estimator needs a positive-definite "
                 "one (or exactly known rotations throughout)"};
  }
  if (mode == 1) {
    if (Status s = detail::translation_weighable(edge, from, to); !s) return Error{s.message()};
  }
  // A loop between known frames exists only once the map has a mode, and then it is `mode`.
  if (fi && fj && mode == 1) {  // the loop must close exactly in rotation
    const Pose pred = between(m.current(*fi), m.current(*fj));
    const typename Pose::Tangent d = minus(pred, at.mean);
    const double gap = d.template tail<kR>().norm();
    if (gap > 1e-9) {
      return Error{"AT '" + name + "' (" + from + " -> " + to +
                   ") closes a loop of exactly known rotations with a rotation error of " +
                   std::to_string(gap) + " rad"};
    }
  }
  // From here on the map changes: any failure puts it back as it was.
  m.begin_step();
  if (m.mode < 0) {
    m.mode = mode;
    m.bs = mode == 1 ? kT : Impl::B;
  }
  Factor<Pose> f;
  f.z = at.mean;
  f.W = mode == 1 ? MatrixXd(detail::translation_information_of(edge, w)) : MatrixXd(w.information);
  f.U = lower_cholesky(f.W);
  StepReport rep;
  if (fi && fj) {
    f.i = *fi;
    f.j = *fj;
    m.factors.push_back(f);
    if (Status s = m.measurement(m.factors.back()); !s) return m.roll_back(s.message());
    rep.kind = StepKind::kMeasurement;
    ++m.stats.measurements;
  } else {
    const bool new_to = !fj.has_value();
    auto nf = m.net.add_frame(new_to ? to : from);
    if (!nf) return m.roll_back(nf.error().message);
    const FrameId n = nf.value();
    f.i = new_to ? *fi : n;
    f.j = new_to ? n : *fj;
    m.block.push_back(-1);
    m.x0.push_back(new_to ? compose(m.current(*fi), at.mean)
                          : compose(m.current(*fj), inverse(at.mean)));
    if (!m.chol) {
      if (Status s = m.refactor(64); !s) return m.roll_back(s.message());
    }
    // (the factor joins the list once the new frame has its block: a refactor for capacity
    // inside add_frame_through must not see it)
    if (Status s = m.add_frame_through(f, n); !s) return m.roll_back(s.message());
    m.factors.push_back(f);
    rep.kind = StepKind::kMotion;
    rep.frame = n;
    ++m.stats.motions;
  }
  auto added = m.net.add_at(name, m.factors.back().i, m.factors.back().j, at, noise);
  if (!added) {  // a duplicate name: keep the AT under a unique one
    (void)m.net.add_at(name + "#" + std::to_string(m.net.at_count()), m.factors.back().i,
                       m.factors.back().j, at, noise);
  }
  if (Status s = m.settle(rep); !s) return m.roll_back(s.message());
  m.checkpoint.reset();
  return rep;
}

template <class Pose>
Expected<FeasibilityReport<Pose>> RecursiveEstimator<Pose>::feasibility(FrameId sensor,
                                                                        FrameId object,
                                                                        const FieldOfView& fov,
                                                                        double confidence) const {
  auto rel = relative(sensor, object);
  if (!rel) return rel.error();
  const Eigen::Vector2d m = rel->mean.translation().template head<2>();
  const Eigen::Matrix2d C = rel->cov.template topLeftCorner<2, 2>();
  auto f = atnet::feasibility(m, C, fov, confidence);
  if (!f) return f.error();
  return FeasibilityReport<Pose>{rel.value(), f.value()};
}

template <class Pose>
Expected<SensingReport<Pose>> RecursiveEstimator<Pose>::sense(
    FrameId from, FrameId to, std::span<const ApproxTransform<Pose>> sensings,
    double gate_probability) {
  Impl& m = *impl_;
  constexpr int kT = Impl::kT;
  if (Status s = m.check_frame(from); !s) return Error{s.message()};
  if (Status s = m.check_frame(to); !s) return Error{s.message()};
  if (sensings.empty()) return Error{"no sensings to merge"};
  if (!(gate_probability > 0.0 && gate_probability < 1.0))
    return Error{"the gate probability must be in (0, 1)"};
  for (std::size_t k = 0; k < sensings.size(); ++k) {
    if (Status s = check_covariance(sensings[k].cov); !s)
      return Error{"sensing " + std::to_string(k + 1) + ": " + s.message()};
    if (!is_finite(sensings[k].mean))
      return Error{"sensing " + std::to_string(k + 1) + ": the mean is not finite"};
  }
  auto merged = merge_all(sensings);
  if (!merged) return Error{"merging the sensings: " + merged.error().message};
  const ApproxTransform<Pose> z = merged.value();
  const ApproxTransform<Pose> pred = m.relative(from, to);
  SensingReport<Pose> rep;
  rep.merged = static_cast<int>(sensings.size());
  rep.observation = pose_vector(z.mean);
  rep.observation_cov = z.cov;
  rep.predicted = pose_vector(pred.mean);
  rep.innovation_cov = pred.cov + z.cov;
  const VectorXd nu = minus(z.mean, pred.mean);
  if (m.linear()) {  // rotations are exact: the gate is on the translation
    const double gap = nu.tail(Impl::kR).norm();
    rep.gate = chi2_gate(nu.head(kT), rep.innovation_cov.topLeftCorner(kT, kT), gate_probability);
    if (gap > 1e-9) {
      rep.gate.accepted = false;
      rep.gate.distance_squared = std::numeric_limits<double>::infinity();
    }
  } else {
    rep.gate = chi2_gate(nu, rep.innovation_cov, gate_probability);
  }
  if (!rep.gate.accepted) {
    rep.step.kind = StepKind::kRejected;
    ++m.stats.rejected;
    return rep;
  }
  const std::string name = "sensing" + std::to_string(++m.sensings);
  auto step = add(name, m.net.frame(from).name, m.net.frame(to).name, z);
  if (!step) return step.error();
  rep.applied = true;
  rep.step = step.value();
  return rep;
}

template <class Pose>
Expected<SensingReport<Pose>> RecursiveEstimator<Pose>::sense_polar(
    FrameId from, FrameId to, std::span<const PolarSensing> sensings, double gate_probability) {
  Impl& m = *impl_;
  constexpr int kT = Impl::kT;
  if (Status s = m.check_frame(from); !s) return Error{s.message()};
  if (Status s = m.check_frame(to); !s) return Error{s.message()};
  if (from == to) return Error{"a polar sensing relates two different frames"};
  if (sensings.empty()) return Error{"no sensings to merge"};
  if (!(gate_probability > 0.0 && gate_probability < 1.0))
    return Error{"the gate probability must be in (0, 1)"};
  if (m.linear()) {
    return Error{
        "a polar sensing is nonlinear in a map without angular error: map it to an AT "
        "first (atnet::polar_to_cartesian, Appendix B) and use sense()"};
  }
  // Merge in polar coordinates (Eqs. 8–10 on vectors, bearings wrapped).
  VectorXd z;
  MatrixXd C;
  for (const auto& s : sensings) {
    if (s.z.size() != kT || s.cov.rows() != kT || s.cov.cols() != kT)
      return Error{"a polar sensing has " + std::to_string(kT) + " components here"};
    if (Status st = check_positive_definite(s.cov); !st)
      return Error{"polar sensing covariance: " + st.message()};
    if (!s.z.allFinite() || s.z(0) <= 0.0) return Error{"a polar sensing needs a range > 0"};
    if (z.size() == 0) {
      z = s.z;
      C = s.cov;
      continue;
    }
    const Eigen::LLT<MatrixXd> sum(C + s.cov);
    const MatrixXd K = sum.solve(C).transpose();  // C (C + C₂)⁻¹
    z = z + K * polar_difference(s.z, z);
    for (int k = 1; k < kT; ++k) z(k) = wrap_angle(z(k));
    C = symmetrized(MatrixXd(C - K * C));
  }
  const ApproxTransform<Pose> pred = m.relative(from, to);
  MatrixXd H;
  const VectorXd h = polar_of(VectorXd(pred.mean.translation()), &H);
  SensingReport<Pose> rep;
  rep.merged = static_cast<int>(sensings.size());
  rep.observation = z;
  rep.observation_cov = C;
  rep.predicted = h;
  rep.innovation_cov = H * pred.cov.template topLeftCorner<kT, kT>() * H.transpose() + C;
  rep.gate = chi2_gate(polar_difference(z, h), rep.innovation_cov, gate_probability);
  if (!rep.gate.accepted) {
    rep.step.kind = StepKind::kRejected;
    ++m.stats.rejected;
    return rep;
  }
  Factor<Pose> f;
  f.polar = true;
  f.i = from;
  f.j = to;
  f.p = z;
  f.W = C.inverse();
  f.U = lower_cholesky(f.W);
  m.factors.push_back(f);
  if (Status s = m.measurement(m.factors.back()); !s) return Error{s.message()};
  if (Status s = m.settle(rep.step); !s) return Error{s.message()};
  rep.step.kind = StepKind::kMeasurement;
  ++m.stats.measurements;
  rep.applied = true;
  return rep;
}

template <class Pose>
Expected<Plan<Pose>> RecursiveEstimator<Pose>::plan(FrameId i, FrameId j,
                                                    const Covariance& sensing_cov, FrameId a,
                                                    FrameId b,
                                                    const std::optional<Polygon>& region) const {
  const Impl& m = *impl_;
  if (region) {
    if (Status s = check_convex_polygon(*region); !s) return Error{"region: " + s.message()};
  }
  constexpr int B = Impl::B, kT = Impl::kT;
  for (FrameId f : {i, j, a, b})
    if (Status s = m.check_frame(f); !s) return Error{s.message()};
  if (i == j) return Error{"a proposed sensing relates two different frames"};
  if (Status s = check_covariance(sensing_cov); !s) return Error{"sensing: " + s.message()};
  std::vector<FrameId> S;
  for (FrameId f : {a, b, i, j})
    if (std::find(S.begin(), S.end(), f) == S.end()) S.push_back(f);
  auto slot = [&](FrameId f) {
    return static_cast<int>(std::find(S.begin(), S.end(), f) - S.begin());
  };
  const MatrixXd Sigma = m.joint_covariance(S);
  const int n = B * static_cast<int>(S.size());
  // The sensing of D = Xi⁻¹ Xj, linearised: δD = Ji δi + Jj δj, noise sensing_cov.
  typename Pose::Jacobian Ji, Jj;
  (void)between(m.current(i), m.current(j), &Ji, &Jj);
  const int rows = m.linear() ? kT : B;  // without angular error only the translation is news
  MatrixXd H = MatrixXd::Zero(rows, n);
  H.middleCols(B * slot(i), B) = Ji.topRows(rows);
  H.middleCols(B * slot(j), B) = Jj.topRows(rows);
  const MatrixXd R = sensing_cov.topLeftCorner(rows, rows);
  const MatrixXd SHt = Sigma * H.transpose();
  const MatrixXd innov = H * SHt + R;
  const Eigen::LDLT<MatrixXd> ldlt(innov);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0.0).all()) {
    return Error{
        "the proposed sensing's innovation covariance is singular (an exact sensing of "
        "an exactly known relation)"};
  }
  const MatrixXd after = Sigma - SHt * ldlt.solve(SHt.transpose());
  // relative(a, b) before and after, from the same joint marginal.
  Plan<Pose> out;
  typename Pose::Jacobian Ja, Jb;
  out.before.mean = between(m.current(a), m.current(b), &Ja, &Jb);
  out.after.mean = out.before.mean;
  MatrixXd J = MatrixXd::Zero(B, n);
  J.middleCols(B * slot(a), B) += Ja;
  J.middleCols(B * slot(b), B) += Jb;
  out.before.cov = symmetrized(Covariance(J * Sigma * J.transpose()));
  out.after.cov = symmetrized(Covariance(J * after * J.transpose()));
  if (region) {
    const Eigen::Vector2d c = out.before.mean.translation().template head<2>();
    auto p0 = probability_in_polygon(c, out.before.cov.template topLeftCorner<2, 2>(), *region);
    auto p1 = probability_in_polygon(c, out.after.cov.template topLeftCorner<2, 2>(), *region);
    if (!p0 || !p1) return Error{"region: " + (p0 ? p1.error().message : p0.error().message)};
    out.probability_before = p0.value();
    out.probability_after = p1.value();
  }
  return out;
}

template <class Pose>
const Network<Pose>& RecursiveEstimator<Pose>::network() const {
  return impl_->net;
}
template <class Pose>
bool RecursiveEstimator<Pose>::started() const {
  return impl_->ref >= 0;
}
template <class Pose>
bool RecursiveEstimator<Pose>::linear() const {
  return impl_->linear();
}
template <class Pose>
FrameId RecursiveEstimator<Pose>::reference() const {
  return impl_->ref;
}
template <class Pose>
Pose RecursiveEstimator<Pose>::pose(FrameId f) const {
  return impl_->current(f);
}
template <class Pose>
std::vector<Pose> RecursiveEstimator<Pose>::poses() const {
  impl_->ensure_delta();
  std::vector<Pose> out(impl_->net.frame_count());
  for (FrameId f = 0; f < impl_->net.frame_count(); ++f) out[f] = impl_->current(f);
  return out;
}
template <class Pose>
Expected<ApproxTransform<Pose>> RecursiveEstimator<Pose>::relative(FrameId a, FrameId b) const {
  if (Status s = impl_->check_frame(a); !s) return Error{s.message()};
  if (Status s = impl_->check_frame(b); !s) return Error{s.message()};
  return impl_->relative(a, b);
}
template <class Pose>
double RecursiveEstimator<Pose>::chi2() const {
  return impl_->chi2();
}

template <class Pose>
Expected<int> RecursiveEstimator<Pose>::relinearise(int max_iterations, double tolerance) {
  Impl& m = *impl_;
  if (!m.chol || m.linear()) return 0;
  double prev = m.chi2();
  int it = 0;
  while (it < max_iterations) {
    if (Status s = m.relinearise_once(); !s) return Error{s.message()};
    ++it;
    const double now = m.chi2();
    const bool small = m.largest_step() < 1e-10;
    if (small || std::abs(prev - now) <= tolerance * std::max(prev, 1e-300)) break;
    prev = now;
  }
  return it;
}

template <class Pose>
Estimate<Pose> RecursiveEstimator<Pose>::estimate() const {
  Estimate<Pose> e;
  e.poses = poses();
  if (impl_->ref >= 0) e.reference = {impl_->ref};
  e.chi2_final = chi2();
  e.chi2_initial = e.chi2_final;
  e.iterations = impl_->stats.relinearisations;
  e.reason = impl_->linear() ? StopReason::kLinear : StopReason::kConverged;
  e.message = "recursive: " + std::to_string(impl_->factors.size()) + " updates, " +
              std::to_string(impl_->stats.relinearisations) + " re-linearisations";
  return e;
}

template <class Pose>
RecursiveStatistics RecursiveEstimator<Pose>::statistics() const {
  RecursiveStatistics s = impl_->stats;
  s.factor_nonzeros = impl_->chol ? impl_->factor_nonzeros() : 0.0;
  return s;
}

namespace {

// Section 6.2 for a group of sensings of one relation (ATs, oriented from → to, or polar).
template <class Pose>
Expected<SensingOutcome> sense_group(RecursiveEstimator<Pose>& est, const Network<Pose>& net,
                                     FrameId from, FrameId to,
                                     std::span<const ApproxTransform<Pose>> ats,
                                     std::span<const PolarSensing> polar, const std::string& name,
                                     int line, double gate) {
  SensingOutcome out;
  out.name = name;
  out.line = line;
  out.polar = !polar.empty();
  out.merged = static_cast<int>(out.polar ? polar.size() : ats.size());
  if (out.merged > 1) out.name += "+" + std::to_string(out.merged - 1);
  const auto& map = est.network();
  const auto a = map.find_frame(net.frame(from).name), b = map.find_frame(net.frame(to).name);
  if (net.frame(from).field_of_view) {
    auto f = est.feasibility(*a, *b, *net.frame(from).field_of_view, 0.9);
    if (f) out.feasibility = f->feasibility;
  }
  auto r = out.polar ? est.sense_polar(*a, *b, polar, gate) : est.sense(*a, *b, ats, gate);
  if (!r) return Error{(line > 0 ? "line " + std::to_string(line) + ": " : std::string()) +
                       "sensing '" + name + "': " + r.error().message};
  out.applied = r->applied;
  out.distance_squared = r->gate.distance_squared;
  out.threshold = r->gate.threshold;
  return out;
}

}  // namespace

template <class Pose>
Expected<RecursiveEstimator<Pose>> replay(
    const Network<Pose>& net, const RecursiveOptions& options,
    const std::function<void(AtId, const StepReport&, const RecursiveEstimator<Pose>&)>&
        after_each,
    ReplayReport* report) {
  if (net.frame_count() == 0) return Error{"the network is empty"};
  if (net.at_count() == 0) return Error{"the network has no ATs"};
  if (!(options.gate_probability > 0 && options.gate_probability < 1))
    return Error{"the gate probability must be in (0, 1)"};
  const auto fixed = net.fixed_frames();
  if (fixed.size() > 1) {
    return Error{"the network fixes " + std::to_string(fixed.size()) +
                 " frames; the recursive estimator has one reference frame"};
  }
  const FrameId ref = default_reference(net).front();
  RecursiveEstimator<Pose> est(options);
  if (auto s = est.start(net.frame(ref).name, net.frame(ref).initial.value_or(Pose())); !s)
    return s.error();
  ReplayReport local;
  ReplayReport& rep_out = report ? *report : local;
  // ATs in file order; one between two frames not yet in the map waits until one of them is.
  std::vector<std::vector<AtId>> waiting(net.frame_count());  // at both of its frames
  // (An AT waits only on its first visit: when it is released, one of its frames is known.)
  std::vector<char> known(net.frame_count(), 0), done(net.at_count(), 0);
  known[ref] = 1;
  auto same_relation = [&](const Edge<Pose>& x, const Edge<Pose>& y) {
    return (x.from == y.from && x.to == y.to) || (x.from == y.to && x.to == y.from);
  };
  const auto& polar = net.polar_sensings();
  std::size_t next_polar = 0;
  // A range-bearing sensing not yet processed comes before the AT `k`.
  auto polar_before = [&](int k) {
    return next_polar < polar.size() && polar[next_polar].after_ats <= k;
  };
  // The range-bearing sensings placed before the AT `k` (all of them when k = at_count).
  auto polar_until = [&](int k) -> Status {
    while (polar_before(k)) {
      const PolarRecord& p = polar[next_polar];
      std::vector<PolarSensing> group = {{p.z, p.cov}};
      std::size_t n = next_polar + 1;
      while (n < polar.size() && polar[n].after_ats <= k && polar[n].from == p.from &&
             polar[n].to == p.to)
        group.push_back({polar[n].z, polar[n].cov}), ++n;
      next_polar = n;
      if (!known[p.from] || !known[p.to]) {
        SensingOutcome o;
        o.name = p.name, o.line = p.line, o.polar = true, o.merged = static_cast<int>(group.size());
        o.note = "not used: frame '" + net.frame(known[p.from] ? p.to : p.from).name +
                 "' is not in the map yet (a range-bearing sensing cannot bring it in)";
        rep_out.sensings.push_back(o);
        continue;
      }
      auto o = sense_group<Pose>(est, net, p.from, p.to, {}, group, p.name, p.line,
                                 options.gate_probability);
      if (!o) return o.error();
      rep_out.sensings.push_back(o.value());
    }
    return {};
  };
  for (AtId k = 0; k < net.at_count(); ++k) {
    if (Status s = polar_until(k); !s) return Error{s.message()};
    const auto& first = net.at(k);
    if (first.kind == AtKind::kSensing && !done[k] && known[first.from] && known[first.to]) {
      // Sensings of one relation in a row (no range-bearing one between them) are merged
      // (Eqs. 8-10), then gated.
      std::vector<ApproxTransform<Pose>> group;
      AtId j = k;
      for (; j < net.at_count() && net.at(j).kind == AtKind::kSensing &&
             same_relation(net.at(j), first) && !polar_before(j);
           ++j) {
        const auto& e = net.at(j);
        group.push_back(e.from == first.from ? e.at : reverse(e.at));
        done[j] = 1;
      }
      auto o = sense_group<Pose>(est, net, first.from, first.to, group, {}, first.name, first.line,
                                 options.gate_probability);
      if (!o) return o.error();
      rep_out.sensings.push_back(o.value());
      k = j - 1;
      continue;
    }
    std::vector<AtId> ready = {k};
    while (!ready.empty()) {
      const AtId j = ready.back();
      ready.pop_back();
      if (done[j]) continue;
      const auto& e = net.at(j);
      if (!known[e.from] && !known[e.to]) {
        waiting[e.from].push_back(j);
        waiting[e.to].push_back(j);
        continue;
      }
      auto rep = est.add(e.name, net.frame(e.from).name, net.frame(e.to).name, e.at, e.file_noise);
      if (!rep) {
        return Error{(e.line > 0 ? "line " + std::to_string(e.line) + ": " : std::string()) +
                     rep.error().message};
      }
      done[j] = 1;
      if (e.kind == AtKind::kSensing) {
        SensingOutcome o;
        o.name = e.name, o.line = e.line, o.applied = true;
        o.note = "first sighting: taken as an AT (no prediction to gate it against)";
        rep_out.sensings.push_back(o);
      }
      if (after_each) after_each(j, rep.value(), est);
      for (FrameId f : {e.from, e.to}) {
        if (known[f]) continue;
        known[f] = 1;
        // Released in their file order (the stack pops the last pushed first).
        for (auto it = waiting[f].rbegin(); it != waiting[f].rend(); ++it) ready.push_back(*it);
        waiting[f].clear();
      }
    }
  }
  if (Status s = polar_until(net.at_count()); !s) return Error{s.message()};
  // Every AT was processed or is still waiting: those never reached from the reference.
  const auto pending = std::count(done.begin(), done.end(), 0);
  if (pending > 0) {
    std::string where;
    int listed = 0;
    for (AtId w = 0; w < net.at_count() && listed < 5; ++w)
      if (!done[w] && listed++ < 5) {
        const auto& e = net.at(w);
        where += (listed > 1 ? ", " : " ") + std::string("'") + e.name + "'" +
                 (e.line > 0 ? " (line " + std::to_string(e.line) + ")" : "");
      }
    return Error{std::to_string(pending) + " AT(s) are not connected to the reference frame '" +
                 net.frame(ref).name + "' by any chain of ATs:" + where +
                 (pending > 5 ? " ..." : "")};
  }
  return est;
}

#define AT_INSTANTIATE(Pose)                          \
  template class RecursiveEstimator<Pose>;            \
  template Expected<RecursiveEstimator<Pose>> replay( \
      const Network<Pose>&, const RecursiveOptions&,  \
      const std::function<void(AtId, const StepReport&, const RecursiveEstimator<Pose>&)>&, \
      ReplayReport*);

AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
