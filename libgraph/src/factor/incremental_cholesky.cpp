#include "factor/incremental_cholesky.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>
#include <string>

#include "factor/fixed_block_cholesky.hpp"
#include "factor/block_kernels.hpp"
#include "factor/path_solve.hpp"
#include "factor/small_cholesky.hpp"
#include "batch/problem.hpp"

namespace atnet::graph {
namespace {

std::atomic<int> fail_after{-1};

// One call of factorize() or update() against the test seam: true when this one is to fail.
bool seam_fires() {
  const int n = fail_after.load();
  if (n < 0) return false;
  fail_after.store(n - 1);
  return n == 0;
}

template <int K>
class FactorOf final : public IncrementalCholesky {
 public:
  using Block = Eigen::Matrix<double, K, K>;
  using Vec = Eigen::Matrix<double, K, 1>;

  int block_size() const override { return K; }
  int blocks() const override { return static_cast<int>(pos_.size()); }

  void begin(int blocks, const std::vector<std::pair<int, int>>& pairs,
             const std::vector<int>& order) override {
    in_part_ = false;
    by_updates_ = false;
    y_.clear();
    // The old factor goes now, before the new one is built: the two together were the
    // recursive estimator's peak memory.
    std::vector<Column>().swap(col_);
    std::vector<Block>().swap(arena_);
    pos_.clear();
    block_at_.clear();
    nonzeros_ = 0.0;
    failed_ = -1;
    fresh_ = std::make_unique<FixedBlockCholesky<K>>(K, BlockPattern::analyse(blocks, pairs, order));
    fresh_g_ = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(K) * blocks);
  }

  void add_term(int i, int j, const Eigen::MatrixXd& Ji, const Eigen::MatrixXd& Jj,
                const Eigen::MatrixXd& W, const Eigen::VectorXd& e) override {
    if (!fresh_ && !in_part_)
      throw std::logic_error("IncrementalCholesky::add_term before begin or begin_part");
    // (at most 6 rows: fixed-capacity matrices, no allocation per term)
    using Jacobian = Eigen::Matrix<double, Eigen::Dynamic, K, 0, 6, K>;
    using Information = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;
    using Residual = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;
    const Jacobian Ai = Ji, Aj = Jj;
    const Information Wf = W;
    const Residual ef = e;
    if (fresh_) {
      detail::add_normal_term(*fresh_, fresh_g_, K, i, j,
                              [&](int u, int v) { return fresh_->slot(u, v); }, Ai, Aj, Wf, ef);
      return;
    }
    // Into A only: a diagonal block accumulates H_kk whole in L_kk's place, b_k in y_k's, and
    // H(q, p) (q after p) in L_qp's place.
    const int pi = i >= 0 ? pos_[i] : -1, pj = j >= 0 ? pos_[j] : -1;
    const bool ai = pi >= 0 && part_[pi], aj = pj >= 0 && part_[pj];
    if (!ai && !aj) return;
    const Jacobian WAi = Wf * Ai, WAj = Wf * Aj;
    if (ai) {
      col_[pi].d.noalias() += Ai.transpose() * WAi;
      y_[pi].noalias() -= WAi.transpose() * ef;
    }
    if (aj) {
      col_[pj].d.noalias() += Aj.transpose() * WAj;
      y_[pj].noalias() -= WAj.transpose() * ef;
    }
    if (ai && aj && pi != pj) {
      if (pi < pj)
        block_at_row(pi, pj).noalias() += Aj.transpose() * WAi;
      else
        block_at_row(pj, pi).noalias() += Ai.transpose() * WAj;
    }
  }

  Status factorize() override {
    if (!fresh_) throw std::logic_error("IncrementalCholesky::factorize before begin");
    failed_ = -1;
    fresh_->set_threads(threads_);
    if (Status s = fresh_->factorize(); !s) {
      failed_ = fresh_->failed_block();
      fresh_.reset();
      col_.clear();
      return s;
    }
    const BlockPattern& p = *fresh_->pattern();
    const int n = p.blocks;
    pos_ = p.pinv;
    block_at_ = p.order;
    col_.resize(n);
    y_.assign(n, Vec::Zero());
    // The columns take over the factor's blocks and its pattern's rows as they are (no copy).
    nonzeros_ = fresh_->factor_nonzeros();
    arena_ = fresh_->release_factor_blocks();
    arena_pattern_ = fresh_->pattern();
    for (int k = 0; k < n; ++k) {
      Column& c = col_[k];
      c.d = fresh_->factor_diagonal(k);
      c.count = p.l_start[k + 1] - p.l_start[k];
      c.own = false;
      c.shared_rows = p.l_row.data() + p.l_start[k];
      c.shared_l = arena_.data() + p.l_start[k];
      y_[k] = -fresh_g_.template segment<K>(K * block_at_[k]);
    }
    fresh_.reset();
    fresh_g_.resize(0);
    // y = L⁻¹ b, by columns.
    for (int k = 0; k < n; ++k) {
      const Column& c = col_[k];
      c.d.template triangularView<Eigen::Lower>().solveInPlace(y_[k]);
      for (int q = 0; q < c.count; ++q) y_[c.rows()[q]].noalias() -= c.l()[q] * y_[k];
    }
    if (seam_fires()) return Error{"a factorisation failed (an injected failure: the test seam)"};
    return {};
  }

  int failed_block() const override { return failed_; }
  void set_threads(int threads) override { threads_ = threads; }

  // A of begin_part(blocks): marked in part_, listed in part_cols_.
  void mark_part(const std::vector<int>& blocks) const {
    const int n = static_cast<int>(col_.size());
    part_.assign(n, 0);
    part_cols_.clear();
    for (int b : blocks) {
      if (b < 0 || b >= n) throw std::logic_error("IncrementalCholesky::begin_part: no such block");
      for (int p = pos_[b]; p != -1 && !part_[p]; p = parent(p)) {
        part_[p] = 1;
        part_cols_.push_back(p);
      }
    }
  }

  double part_products(const std::vector<int>& blocks) const override {
    if (in_part_) throw std::logic_error("IncrementalCholesky::part_products during a part");
    mark_part(blocks);
    double products = 0.0;
    for (int j = 0, n = static_cast<int>(col_.size()); j < n; ++j) {
      const double s = col_[j].count - (part_[j] ? 0 : first_row_in_part(col_[j]));
      products += s * (s + 1) / 2;
    }
    return products;
  }

  double products() const override {
    double products = 0.0;
    for (const Column& c : col_) products += c.count * (c.count + 1.0) / 2;
    return products;
  }

  std::vector<int> begin_part(const std::vector<int>& blocks) override {
    if (fresh_) throw std::logic_error("IncrementalCholesky::begin_part between begin and factorize");
    mark_part(blocks);
    std::sort(part_cols_.begin(), part_cols_.end());
    std::vector<int> out;
    out.reserve(part_cols_.size());
    for (int k : part_cols_) {
      Column& c = col_[k];
      c.d.setZero();
      Block* l = c.l();
      for (int q = 0; q < c.count; ++q) l[q].setZero();
      y_[k].setZero();
      out.push_back(block_at_[k]);
    }
    in_part_ = true;
    return out;
  }

  Status factorize_part() override {
    if (!in_part_) throw std::logic_error("IncrementalCholesky::factorize_part before begin_part");
    in_part_ = false;
    failed_ = -1;
    // The columns outside A at their rows in A (a suffix of their rows: A is closed upward).
    for (int j = 0, n = static_cast<int>(col_.size()); j < n; ++j) {
      if (part_[j]) continue;
      const Column& c = col_[j];
      const int from = first_row_in_part(c);
      if (from < c.count) take_off(c, from, y_[j]);
    }
    // A's columns in order (right-looking): L_kk L_kkᵀ = H̃_kk, L_ik = H̃_ik L_kk⁻ᵀ,
    // y_k = L_kk⁻¹ b̃_k, then their products off the columns above.
    for (int k : part_cols_) {
      Column& c = col_[k];
      Block L;
      if (!atnet::detail::small_cholesky<K>(c.d, L) || !L.allFinite()) return not_positive_at(k);
      c.d = L;
      const Block Linv = atnet::detail::small_lower_inverse<K>(L);
      Block* l = c.l();
      for (int q = 0; q < c.count; ++q) l[q] = (l[q] * Linv.transpose()).eval();
      y_[k] = (Linv * y_[k]).eval();
      take_off(c, 0, y_[k]);
    }
    if (seam_fires()) return Error{"a factorisation failed (an injected failure: the test seam)"};
    return {};
  }

  void begin_by_updates(int blocks, const std::vector<int>& order) override {
    in_part_ = false;
    by_updates_ = true;
    fresh_.reset();
    failed_ = -1;
    block_at_ = order;
    std::vector<Block>().swap(arena_);
    pos_.assign(blocks, 0);
    for (int k = 0; k < blocks; ++k) pos_[order[k]] = k;
    col_.assign(blocks, Column{});
    y_.assign(blocks, Vec::Zero());
    nonzeros_ = static_cast<double>(blocks) * K * (K + 1) / 2;
  }

  bool built_by_updates() const override { return by_updates_; }

  Status check_pivots() override {
    failed_ = -1;
    for (std::size_t k = 0; k < col_.size(); ++k)
      if (!pivots_positive(col_[k])) return not_positive_at(static_cast<int>(k));
    return {};
  }

  void append_block() override {
    pos_.push_back(static_cast<int>(col_.size()));
    block_at_.push_back(static_cast<int>(pos_.size()) - 1);
    col_.emplace_back();
    y_.push_back(Vec::Zero());
    nonzeros_ += K * (K + 1) / 2;
  }

  Status update(int i, const Eigen::MatrixXd& Ci, int j, const Eigen::MatrixXd& Cj,
                const Eigen::VectorXd& z, bool check) override {
    const int r = static_cast<int>(z.size());
    if (r < 1 || r > K || (i >= 0 && (Ci.rows() != K || Ci.cols() != r)) ||
        (j >= 0 && (Cj.rows() != K || Cj.cols() != r)))
      throw std::logic_error("IncrementalCholesky::update: wrong sizes");
    Status s;
    switch (r) {
      case 1: s = sweep_if<1>(i, Ci, j, Cj, z, check); break;
      case 2: s = sweep_if<2>(i, Ci, j, Cj, z, check); break;
      case 3: s = sweep_if<3>(i, Ci, j, Cj, z, check); break;
      case 4: s = sweep_if<4>(i, Ci, j, Cj, z, check); break;
      case 5: s = sweep_if<5>(i, Ci, j, Cj, z, check); break;
      default: s = sweep_if<6>(i, Ci, j, Cj, z, check); break;
    }
    if (!s) return s;
    if (seam_fires()) return Error{"an update of the factor failed (an injected failure: the test seam)"};
    return {};
  }

  Eigen::VectorXd solution_block(int b) const override {
    std::vector<int>& path = path_;
    path.clear();
    for (int j = pos_[b]; j != -1; j = parent(j)) path.push_back(j);
    grow(x_, col_.size());
    for (auto it = path.rbegin(); it != path.rend(); ++it) back_substitute(*it);
    return x_[pos_[b]];
  }

  Eigen::VectorXd solution() const override {
    const int n = static_cast<int>(col_.size());
    grow(x_, col_.size());
    for (int k = n - 1; k >= 0; --k) back_substitute(k);
    Eigen::VectorXd out(static_cast<Eigen::Index>(K) * n);
    for (int k = 0; k < n; ++k) out.template segment<K>(K * block_at_[k]) = x_[k];
    return out;
  }

  Eigen::MatrixXd inverse_blocks(const std::vector<int>& blocks) const override {
    const int nb = static_cast<int>(blocks.size());
    const int m = K * nb;
    Eigen::MatrixXd S = Eigen::MatrixXd::Zero(m, m);
    if (nb == 0) return S;
    std::vector<int> starts;
    for (int b : blocks) starts.push_back(pos_[b]);
    const Tree tree{static_cast<int>(col_.size()), this};
    const std::vector<int> path = detail::etree_paths(tree, starts, mark_);
    // Ŵ = L⁻¹ E along the paths, then H⁻¹ at the blocks = Σ_j Ŵ_jᵀ Ŵ_j.
    detail::forward_block_paths<K>(tree, starts, path, wide_);
    const std::size_t per = static_cast<std::size_t>(K) * m;
    using Wide = Eigen::Map<Eigen::Matrix<double, K, Eigen::Dynamic>>;
    auto at = [&](int row) { return Wide(&wide_[per * row], K, m); };
    for (int j : path) {
      Wide wj = at(j);
      S.noalias() += wj.transpose() * wj;
      wj.setZero();
    }
    return S;
  }

  double nonzeros() const override { return nonzeros_; }

  Eigen::MatrixXd dense_product() const override {
    const Eigen::MatrixXd L = dense_factor();
    const Eigen::MatrixXd H = L * L.transpose();
    const int n = static_cast<int>(col_.size());
    Eigen::MatrixXd out(K * n, K * n);
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b)
        out.block(K * block_at_[a], K * block_at_[b], K, K) = H.block(K * a, K * b, K, K);
    return out;
  }

  Eigen::VectorXd right_hand_side() const override {
    const int n = static_cast<int>(col_.size());
    Eigen::VectorXd y(K * n);
    for (int k = 0; k < n; ++k) y.template segment<K>(K * k) = y_[k];
    const Eigen::VectorXd b = dense_factor() * y;
    Eigen::VectorXd out(K * n);
    for (int k = 0; k < n; ++k) out.template segment<K>(K * block_at_[k]) = b.segment(K * k, K);
    return out;
  }

 private:
  // Column k of L: L_kk (lower triangular) and the blocks L_ik below it at positions i,
  // increasing. After a rebuild the blocks and rows lie in the rebuild's storage (arena_ and its
  // pattern); a column that fills in moves them to vectors of its own.
  struct Column {
    Block d = Block::Zero();
    int count = 0;  // blocks below the diagonal
    bool own = true;
    const int* shared_rows = nullptr;  // while !own
    Block* shared_l = nullptr;
    std::vector<int> own_rows;  // while own
    std::vector<Block> own_l;
    const int* rows() const { return own ? own_rows.data() : shared_rows; }
    Block* l() { return own ? own_l.data() : shared_l; }
    const Block* l() const { return own ? own_l.data() : shared_l; }
  };
  // The factor's columns as path_solve.hpp reads them.
  struct Tree {
    int n;
    const FactorOf* f;
    int parent(int j) const { return f->parent(j); }
    const Block& diagonal(int j) const { return f->col_[j].d; }
    int below(int j) const { return f->col_[j].count; }
    const int* rows(int j) const { return f->col_[j].rows(); }
    const Block* blocks(int j) const { return f->col_[j].l(); }
  };

  int parent(int j) const { return col_[j].count == 0 ? -1 : col_[j].rows()[0]; }

  // Scratch of at least n entries (new ones value-initialised: zero), grown geometrically as
  // the map grows block by block.
  template <class V>
  static void grow(V& v, std::size_t n) {
    if (v.size() < n) v.resize(std::max(n, 2 * v.size()));
  }

  // The failure at position k: its block is the failed one.
  Error not_positive_at(int k) {
    failed_ = block_at_[k];
    return Error{"the information matrix is not positive definite at block " +
                 std::to_string(failed_)};
  }

  static bool pivots_positive(const Column& c) {
    for (int a = 0; a < K; ++a)
      if (!(c.d(a, a) > 0.0) || !std::isfinite(c.d(a, a))) return false;
    return true;
  }

  // x_k = L_kk⁻ᵀ (y_k − Σ_i L_ikᵀ x_i) over the rows i below k (whose x must be current).
  void back_substitute(int k) const {
    const Column& c = col_[k];
    Vec v = y_[k];
    for (int q = 0; q < c.count; ++q) v.noalias() -= c.l()[q].transpose() * x_[c.rows()[q]];
    c.d.transpose().template triangularView<Eigen::Upper>().solveInPlace(v);
    x_[k] = v;
  }

  Eigen::MatrixXd dense_factor() const {
    const int n = static_cast<int>(col_.size());
    Eigen::MatrixXd L = Eigen::MatrixXd::Zero(K * n, K * n);
    for (int k = 0; k < n; ++k) {
      const Column& c = col_[k];
      L.block(K * k, K * k, K, K) = c.d.template triangularView<Eigen::Lower>().toDenseMatrix();
      for (int q = 0; q < c.count; ++q) L.block(K * c.rows()[q], K * k, K, K) = c.l()[q];
    }
    return L;
  }

  // Where column c's rows in the part marked begin: they are a suffix of its rows (the part is
  // closed upward, and a column's rows are its ancestors, in order); c.count when none is.
  int first_row_in_part(const Column& c) const {
    int from = c.count;
    while (from > 0 && part_[c.rows()[from - 1]]) --from;
    return from;
  }

  // L_qk's place in column k (the row q must be one of its rows: the structure is the factor's).
  Block& block_at_row(int k, int q) {
    Column& c = col_[k];
    const int* rows = c.rows();
    const int* at = std::lower_bound(rows, rows + c.count, q);
    if (at == rows + c.count || *at != q)
      throw std::logic_error("IncrementalCholesky: a term outside the factor's structure");
    return c.l()[at - rows];
  }

  // Takes column c's products at its rows from `from` on off the columns they are at:
  // H̃(q, p) −= L_qc L_pcᵀ and b̃_p −= L_pc y_c. Column p's rows hold every row of c after p
  // (the elimination tree's structure), so one walk along them finds each.
  void take_off(const Column& c, int from, const Vec& yc) {
    const int* rows = c.rows();
    const Block* l = c.l();
    for (int t = from; t < c.count; ++t) {
      Column& cp = col_[rows[t]];
      cp.d.noalias() -= l[t] * l[t].transpose();
      y_[rows[t]].noalias() -= l[t] * yc;
      const int* prow = cp.rows();
      Block* pl = cp.l();
      int s = 0;
      for (int u = t + 1; u < c.count; ++u) {
        while (s < cp.count && prow[s] < rows[u]) ++s;
        if (s == cp.count || prow[s] != rows[u])
          throw std::logic_error("IncrementalCholesky: a column's rows outside its parent's");
        pl[s].noalias() -= l[u] * l[t].transpose();
      }
    }
  }

  // Column k's rows become the union with the (sorted) rows `more` that are not among them yet:
  // the fill of an update, with zero blocks. A column in the rebuild's storage moves to storage
  // of its own first. Merged in place from the back, so that a column's storage grows with its
  // own size only (a scratch buffer swapped in would hand every column the capacity of the
  // largest merged so far).
  void fill_in(Column& c, const std::vector<int>& more, std::size_t from) {
    const int* rows = c.rows();
    const auto count = static_cast<std::size_t>(c.count);
    std::size_t q = 0, added = 0;
    for (std::size_t a = from; a < more.size(); ++a) {
      while (q < count && rows[q] < more[a]) ++q;
      if (q == count || rows[q] != more[a]) ++added;
    }
    if (added == 0) return;
    const std::size_t old = count;
    if (!c.own) {
      c.own_rows.reserve(old + added);
      c.own_l.reserve(old + added);
      c.own_rows.assign(c.shared_rows, c.shared_rows + old);
      c.own_l.assign(c.shared_l, c.shared_l + old);
      c.own = true;
    }
    std::vector<int>& R = c.own_rows;
    std::vector<Block>& Lb = c.own_l;
    R.resize(old + added);
    Lb.resize(old + added);
    c.count = static_cast<int>(old + added);
    std::size_t k = old + added;  // the next place to fill, from the back
    std::size_t p = old;          // old entries not yet placed: [0, p)
    for (std::size_t a = more.size(); a > from;) {
      const int row = more[a - 1];
      if (p > 0 && R[p - 1] > row) {
        --k, --p;
        R[k] = R[p];
        Lb[k] = Lb[p];
        continue;
      }
      --k, --a;
      if (p > 0 && R[p - 1] == row) {  // already a row: it stays, as it is
        --p;
        R[k] = row;
        Lb[k] = Lb[p];
      } else {
        R[k] = row;
        Lb[k].setZero();
        nonzeros_ += K * K;
      }
    }
  }

  // The rank-R update along the path (R = r, the update's columns, fixed at compile time).
  template <int R>
  Status sweep(int i, const Eigen::MatrixXd& Ci, int j, const Eigen::MatrixXd& Cj,
               const Eigen::VectorXd& zin, bool check) {
    using Row = Eigen::Matrix<double, 1, R>;
    grow(w_, col_.size());
    grow(in_, col_.size());
    std::vector<int>& active = active_;
    active.clear();
    auto seed = [&](int b, const Eigen::MatrixXd& C) {
      if (b < 0) return;
      const int p = pos_[b];
      if (!in_[p]) {
        w_[p].setZero();
        in_[p] = 1;
        active.push_back(p);
      }
      w_[p].template leftCols<R>() += C;
    };
    seed(i, Ci);
    seed(j, Cj);
    std::sort(active.begin(), active.end());
    Eigen::Matrix<double, R, 1> z = zin;
    int bad = -1;
    while (!active.empty()) {
      const int k = active.front();
      Column& c = col_[k];
      fill_in(c, active, 1);
      for (const int* t = c.rows(), *e = t + c.count; t != e; ++t)
        if (!in_[*t]) {
          w_[*t].setZero();
          in_[*t] = 1;
        }
      auto wk = w_[k].template leftCols<R>();
      Vec& yk = y_[k];
      // The reflections, one per row a of the pivot block, found on [L_kk w_k] in turn: the
      // reflection I − τ u uᵀ with u = (α − β, v) takes (α, v) to (β, 0), β = ‖(α, v)‖, where
      // α = L_kk(a, a) and v is row a of w_k after the reflections before it. Its u is u0 at
      // L's column a and v at the update's columns.
      Vec u0s = Vec::Zero(), taus = Vec::Zero();
      Eigen::Matrix<double, R, K> V = Eigen::Matrix<double, R, K>::Zero();  // column a: v
      for (int a = 0; a < K; ++a) {
        const Row v = wk.row(a);
        const double sigma = v.squaredNorm();
        if (sigma == 0.0) continue;  // (the identity: τ = 0)
        const double alpha = c.d(a, a);
        const double beta = std::sqrt(alpha * alpha + sigma);
        const double u0 = alpha > 0.0 ? -sigma / (alpha + beta) : alpha - beta;
        const double tau = 2.0 / (u0 * u0 + sigma);
        const Vec s = tau * (c.d.col(a) * u0 + wk * v.transpose());
        c.d.col(a) -= u0 * s;
        wk.noalias() -= s * v;
        const double sy = tau * (yk(a) * u0 + v.dot(z.transpose()));
        yk(a) -= u0 * sy;
        z -= sy * v.transpose();
        u0s(a) = u0;
        taus(a) = tau;
        V.col(a) = v.transpose();
      }
      // Their product Q = I − Y T Yᵀ, Y = [diag(u0); V], T upper triangular (accumulated
      // forward: T(:a, a) = −τ_a T(:a, :a) Y(:, :a)ᵀ u_a, where Y's columns b < a meet u_a in
      // V only), applied to every row block below at once: [l w] Q = [l w] − P T Yᵀ with
      // P = [l w] Y = l diag(u0) + w V.
      Block T = Block::Zero();
      const Block G = V.transpose() * V;
      for (int a = 0; a < K; ++a) {
        T(a, a) = taus(a);
        for (int b = 0; b < a; ++b) {
          double t = 0.0;
          for (int e = b; e < a; ++e) t += T(b, e) * G(e, a);
          T(b, a) = -taus(a) * t;
        }
      }
      const Eigen::Matrix<double, K, R> VT = T * V.transpose();  // T Vᵀ
      const Block UT = T * u0s.asDiagonal();                       // T diag(u0)
      if (c.count > 0)
        detail::apply_reflections<K>(c.l()->data(), w_.data()->data(), c.rows(), c.count, R,
                                     u0s.data(), V.data(),
                                     UT.data(), VT.data());
      wk.setZero();
      in_[k] = 0;
      if (check && bad < 0 && !pivots_positive(c)) bad = k;
      active.assign(c.rows(), c.rows() + c.count);
    }
    if (bad >= 0) return not_positive_at(bad);
    return {};
  }

  template <int R>
  Status sweep_if(int i, const Eigen::MatrixXd& Ci, int j, const Eigen::MatrixXd& Cj,
                  const Eigen::VectorXd& z, bool check) {
    if constexpr (R > K) {
      throw std::logic_error("IncrementalCholesky::update: more columns than the block size");
    } else {
      return sweep<R>(i, Ci, j, Cj, z, check);
    }
  }

  std::vector<Column> col_;  // by position (elimination order)
  // The last rebuild's blocks below the diagonal (FixedBlockCholesky's, taken over) and its
  // pattern, whose rows they are at: the columns' storage until they fill in.
  std::vector<Block> arena_;
  std::shared_ptr<const BlockPattern> arena_pattern_;
  std::vector<Vec> y_;       // y = L⁻¹ b, by position
  std::vector<int> pos_, block_at_;
  double nonzeros_ = 0.0;
  int failed_ = -1;
  int threads_ = 1;
  std::unique_ptr<FixedBlockCholesky<K>> fresh_;  // between begin() and factorize()
  bool by_updates_ = false;  // built by begin_by_updates()
  // Between begin_part() and factorize_part(): A, by position (part_) and in order.
  bool in_part_ = false;
  mutable std::vector<char> part_;
  mutable std::vector<int> part_cols_;
  Eigen::VectorXd fresh_g_;                        // Σ Jᵀ W e, by block
  // scratch
  std::vector<Block> w_;  // the update's columns by position (the first r used)
  std::vector<char> in_;  // whether a position's w_ is in use
  std::vector<int> active_;
  mutable std::vector<Vec> x_;
  mutable std::vector<int> path_;
  mutable std::vector<double> wide_;
  mutable std::vector<char> mark_;
};

}  // namespace

std::unique_ptr<IncrementalCholesky> IncrementalCholesky::make(int block_size) {
  switch (block_size) {
    case 2: return std::make_unique<FactorOf<2>>();
    case 3: return std::make_unique<FactorOf<3>>();
    case 6: return std::make_unique<FactorOf<6>>();
    default: throw std::logic_error("IncrementalCholesky: block size 2, 3 or 6");
  }
}

void IncrementalCholesky::fail_after_for_testing(int calls) { fail_after.store(calls); }

}  // namespace atnet::graph
