#include "atnet/graph/block_cholesky.hpp"

#include <cholmod.h>

#include <algorithm>
#include <atomic>
#include <numeric>
#include <stdexcept>

namespace atnet::graph {
namespace {

// The test seam: calls of factorize(), to_ldl(), add_row() and update() left before the one that
// fails (−1: none fails).
std::atomic<int> g_calls_before_failure{-1};

// Whether this call is the one to fail (it has done its work: the factor is left modified, as
// a CHOLMOD failure midway would leave it).
bool injected_failure() {
  int left = g_calls_before_failure.load();
  while (left >= 0 && !g_calls_before_failure.compare_exchange_weak(left, left - 1)) {
  }
  return left == 0;
}

const char* kInjected = "injected failure (BlockCholesky test seam)";

}  // namespace

void BlockCholesky::fail_after_for_testing(int calls) { g_calls_before_failure = calls; }

struct BlockCholesky::Impl {
  cholmod_common common;
  cholmod_sparse* A = nullptr;
  cholmod_factor* L = nullptr;
  std::vector<std::vector<int>> column_blocks;  // per block column: sorted off-diagonal block rows
  std::vector<int> diag_index;                  // per scalar column: position of its diagonal
  std::vector<int> perm;                        // a given scalar order (empty: AMD)
  std::vector<int> pinv;                        // per scalar row: its position in the factor
  bool simplicial = false;
  cholmod_dense* X = nullptr;   // the forward solution, by position
  cholmod_dense* DB = nullptr;  // changes of b for the modifications (zero between uses)

  void analyze() {
    if (perm.empty()) {
      L = cholmod_analyze(A, &common);
    } else {
      L = cholmod_analyze_p(A, perm.data(), nullptr, 0, &common);
    }
    if (!L) throw std::runtime_error("cholmod_analyze failed");
    const auto* P = static_cast<const int*>(L->Perm);
    pinv.assign(L->n, 0);
    for (std::size_t k = 0; k < L->n; ++k) pinv[P[k]] = static_cast<int>(k);
  }
};

namespace {
void start_common(cholmod_common& c) {
  cholmod_start(&c);
  c.print = 0;
  c.error_handler = nullptr;
  c.supernodal = CHOLMOD_SUPERNODAL;
  c.nmethods = 1;
  c.method[0].ordering = CHOLMOD_AMD;  // METIS and NESDIS measured no faster here
}

// The upper triangle's pattern by block column: per column, its off-diagonal block rows, sorted
// and unique.
std::vector<std::vector<int>> upper_columns(int blocks,
                                            const std::vector<std::pair<int, int>>& pairs) {
  std::vector<std::vector<int>> cols(blocks);
  for (auto [i, j] : pairs)
    if (i != j) cols[std::max(i, j)].push_back(std::min(i, j));
  for (auto& col : cols) {
    std::sort(col.begin(), col.end());
    col.erase(std::unique(col.begin(), col.end()), col.end());
  }
  return cols;
}
}  // namespace

std::vector<int> BlockCholesky::amd_order(int blocks, const std::vector<std::pair<int, int>>& pairs,
                                          const std::vector<int>& last) {
  std::vector<int> order(blocks);
  if (blocks == 0) return order;
  cholmod_common c;
  start_common(c);
  const std::vector<std::vector<int>> cols = upper_columns(blocks, pairs);
  std::size_t nnz = blocks;
  for (const auto& col : cols) nnz += col.size();
  cholmod_sparse* A = cholmod_allocate_sparse(blocks, blocks, nnz, 1, 1, 1, CHOLMOD_PATTERN, &c);
  auto* p = static_cast<int*>(A->p);
  auto* ri = static_cast<int*>(A->i);
  int k = 0;
  for (int j = 0; j < blocks; ++j) {
    p[j] = k;
    for (int i : cols[j]) ri[k++] = i;
    ri[k++] = j;
  }
  p[blocks] = k;
  int ok = 0;
  if (last.empty()) {
    ok = cholmod_amd(A, nullptr, 0, order.data(), &c);
  } else {
    std::vector<int> member(blocks, 0);
    for (int b : last) member[b] = 1;
    ok = cholmod_camd(A, nullptr, 0, member.data(), order.data(), &c);
  }
  cholmod_free_sparse(&A, &c);
  cholmod_finish(&c);
  if (!ok) std::iota(order.begin(), order.end(), 0);
  return order;
}

BlockCholesky::BlockCholesky(int block_size, int blocks,
                             const std::vector<std::pair<int, int>>& pairs,
                             const std::vector<int>& order, FactorKind kind)
    : impl_(std::make_unique<Impl>()), b_(block_size), n_(blocks) {
  Impl& m = *impl_;
  start_common(m.common);
  if (kind == FactorKind::kSimplicialLdl) {
    m.common.supernodal = CHOLMOD_SIMPLICIAL;
    m.common.final_ll = 0;
  }
  if (!order.empty()) {
    if (static_cast<int>(order.size()) != blocks) throw std::logic_error("order: wrong size");
    m.common.method[0].ordering = CHOLMOD_GIVEN;
    m.common.postorder = 0;  // keep the order exactly (new frames go last)
    m.perm.reserve(static_cast<std::size_t>(blocks) * block_size);
    for (int b : order)
      for (int r = 0; r < block_size; ++r) m.perm.push_back(b * block_size + r);
  }
  m.column_blocks = upper_columns(n_, pairs);
  std::size_t nnz = 0;
  for (const auto& c : m.column_blocks) nnz += c.size() * b_ * b_;
  nnz += static_cast<std::size_t>(n_) * b_ * (b_ + 1) / 2;
  const int dim = b_ * n_;
  m.A = cholmod_allocate_sparse(dim, dim, nnz, /*sorted=*/1, /*packed=*/1, /*stype=*/1,
                                CHOLMOD_REAL, &m.common);
  if (!m.A) throw std::bad_alloc();
  auto* p = static_cast<int*>(m.A->p);
  auto* ri = static_cast<int*>(m.A->i);
  m.diag_index.resize(dim);
  int k = 0;
  for (int bj = 0; bj < n_; ++bj) {
    for (int cj = 0; cj < b_; ++cj) {
      const int col = bj * b_ + cj;
      p[col] = k;
      for (int bi : m.column_blocks[bj])
        for (int r = 0; r < b_; ++r) ri[k++] = bi * b_ + r;
      for (int r = 0; r <= cj; ++r) ri[k++] = bj * b_ + r;
      m.diag_index[col] = k - 1;
    }
  }
  p[dim] = k;
  set_zero();
  m.analyze();
}

BlockCholesky::~BlockCholesky() {
  if (impl_->X) cholmod_free_dense(&impl_->X, &impl_->common);
  if (impl_->DB) cholmod_free_dense(&impl_->DB, &impl_->common);
  if (impl_->L) cholmod_free_factor(&impl_->L, &impl_->common);
  if (impl_->A) cholmod_free_sparse(&impl_->A, &impl_->common);
  cholmod_finish(&impl_->common);
}

BlockCholesky::Slot BlockCholesky::slot(int i, int j) const {
  Slot s;
  s.column = std::max(i, j);
  s.transposed = i > j;
  if (i == j) return s;
  const auto& c = impl_->column_blocks[s.column];
  const auto it = std::lower_bound(c.begin(), c.end(), std::min(i, j));
  if (it == c.end() || *it != std::min(i, j)) throw std::logic_error("block not in the pattern");
  s.offset = static_cast<int>(it - c.begin());
  return s;
}

void BlockCholesky::set_zero() {
  std::fill_n(static_cast<double*>(impl_->A->x), static_cast<int*>(impl_->A->p)[b_ * n_], 0.0);
}

void BlockCholesky::add(const Slot& s, const Eigen::Ref<const Eigen::MatrixXd>& M) {
  const auto* p = static_cast<const int*>(impl_->A->p);
  auto* x = static_cast<double*>(impl_->A->x);
  const int nb = static_cast<int>(impl_->column_blocks[s.column].size());
  for (int cj = 0; cj < b_; ++cj) {
    const int col = s.column * b_ + cj;
    if (s.offset < 0) {
      double* base = x + p[col] + nb * b_;
      for (int r = 0; r <= cj; ++r) base[r] += M(r, cj);
    } else {
      double* base = x + p[col] + s.offset * b_;
      if (s.transposed) {
        for (int r = 0; r < b_; ++r) base[r] += M(cj, r);
      } else {
        for (int r = 0; r < b_; ++r) base[r] += M(r, cj);
      }
    }
  }
}

void BlockCholesky::add_diagonal(int k, double v) {
  static_cast<double*>(impl_->A->x)[impl_->diag_index[k]] += v;
}

double BlockCholesky::diagonal(int k) const {
  return static_cast<const double*>(impl_->A->x)[impl_->diag_index[k]];
}

Status BlockCholesky::factorize() {
  Impl& m = *impl_;
  if (m.simplicial) {
    // Back to a supernodal symbolic factor (the ordering is kept in L->Perm by re-analysis).
    cholmod_free_factor(&m.L, &m.common);
    m.analyze();
    m.simplicial = false;
  }
  failed_block_ = -1;
  const int ok = cholmod_factorize(m.A, m.L, &m.common);
  if (!ok || m.common.status == CHOLMOD_NOT_POSDEF) {
    const auto* perm = static_cast<const int*>(m.L->Perm);
    const int minor = static_cast<int>(m.L->minor);
    const int row = (minor >= 0 && minor < b_ * n_ && perm) ? perm[minor] : minor;
    failed_block_ = row / b_;
    return Error{"the normal equations are not positive definite at block " +
                 std::to_string(row / b_)};
  }
  if (m.common.status < CHOLMOD_OK)
    return Error{"CHOLMOD failed with status " + std::to_string(m.common.status)};
  if (injected_failure()) return Error{kInjected};
  return {};
}

Eigen::MatrixXd BlockCholesky::solve(const Eigen::MatrixXd& rhs) const {
  Impl& m = *impl_;
  const auto rows = static_cast<std::size_t>(rhs.rows()), cols = static_cast<std::size_t>(rhs.cols());
  cholmod_dense* b = cholmod_allocate_dense(rows, cols, rows, CHOLMOD_REAL, &m.common);
  std::copy(rhs.data(), rhs.data() + rhs.size(), static_cast<double*>(b->x));
  cholmod_dense* x = cholmod_solve(CHOLMOD_A, m.L, b, &m.common);
  Eigen::MatrixXd out = Eigen::Map<Eigen::MatrixXd>(static_cast<double*>(x->x), rhs.rows(), rhs.cols());
  cholmod_free_dense(&b, &m.common);
  cholmod_free_dense(&x, &m.common);
  return out;
}

BlockCholesky::Factor BlockCholesky::simplicial_factor() {
  Impl& m = *impl_;
  if (!m.simplicial) {
    cholmod_change_factor(CHOLMOD_REAL, /*to_ll=*/1, /*to_super=*/0, /*to_packed=*/1,
                          /*to_monotonic=*/1, m.L, &m.common);
    m.simplicial = true;
  }
  Factor f;
  f.n = static_cast<int>(m.L->n);
  f.p = static_cast<const int*>(m.L->p);
  f.i = static_cast<const int*>(m.L->i);
  f.x = static_cast<const double*>(m.L->x);
  f.perm = static_cast<const int*>(m.L->Perm);
  return f;
}

double BlockCholesky::factor_nonzeros() const { return impl_->common.lnz; }

Status BlockCholesky::to_ldl() {
  Impl& m = *impl_;
  if (!cholmod_change_factor(CHOLMOD_REAL, /*to_ll=*/0, /*to_super=*/0, /*to_packed=*/0,
                             /*to_monotonic=*/1, m.L, &m.common)) {
    return Error{"CHOLMOD could not convert the factor (status " + std::to_string(m.common.status) +
                 ")"};
  }
  m.simplicial = true;
  if (injected_failure()) return Error{kInjected};
  return {};
}

int BlockCholesky::position(int row) const { return impl_->pinv[row]; }

void BlockCholesky::start_forward(const Eigen::VectorXd& b) {
  Impl& m = *impl_;
  const int n = b_ * n_;
  if (m.X) cholmod_free_dense(&m.X, &m.common);
  if (!m.DB) m.DB = cholmod_zeros(n, 1, CHOLMOD_REAL, &m.common);
  cholmod_dense* B = cholmod_allocate_dense(n, 1, n, CHOLMOD_REAL, &m.common);
  std::copy(b.data(), b.data() + n, static_cast<double*>(B->x));
  cholmod_dense* PB = cholmod_solve(CHOLMOD_P, m.L, B, &m.common);
  m.X = cholmod_solve(CHOLMOD_L, m.L, PB, &m.common);
  cholmod_free_dense(&B, &m.common);
  cholmod_free_dense(&PB, &m.common);
}

const double* BlockCholesky::forward() const {
  return impl_->X ? static_cast<const double*>(impl_->X->x) : nullptr;
}

Eigen::VectorXd BlockCholesky::back_solve() const {
  Impl& m = *impl_;
  cholmod_dense* Z = cholmod_solve(CHOLMOD_DLt, m.L, m.X, &m.common);
  cholmod_dense* x = cholmod_solve(CHOLMOD_Pt, m.L, Z, &m.common);
  Eigen::VectorXd out = Eigen::Map<Eigen::VectorXd>(static_cast<double*>(x->x), b_ * n_);
  cholmod_free_dense(&Z, &m.common);
  cholmod_free_dense(&x, &m.common);
  return out;
}

Status BlockCholesky::add_row(int k, const std::vector<int>& rows,
                              const std::vector<double>& values, double bk) {
  Impl& m = *impl_;
  const int n = b_ * n_;
  cholmod_sparse* R = cholmod_allocate_sparse(n, 1, rows.size(), 0, 1, 0, CHOLMOD_REAL, &m.common);
  if (!R) return Error{"out of memory"};
  static_cast<int*>(R->p)[0] = 0;
  static_cast<int*>(R->p)[1] = static_cast<int>(rows.size());
  std::copy(rows.begin(), rows.end(), static_cast<int*>(R->i));
  std::copy(values.begin(), values.end(), static_cast<double*>(R->x));
  double b2[2] = {bk, 0.0};
  const int ok = m.X ? cholmod_rowadd_solve(k, R, b2, m.L, m.X, m.DB, &m.common)
                     : cholmod_rowadd(k, R, m.L, &m.common);
  cholmod_free_sparse(&R, &m.common);
  if (!ok || m.common.status != CHOLMOD_OK)
    return Error{"row addition failed (CHOLMOD status " + std::to_string(m.common.status) + ")"};
  if (injected_failure()) return Error{kInjected};
  return {};
}

Status BlockCholesky::update(const std::vector<SparseColumn>& C, bool downdate,
                             const SparseColumn& db) {
  Impl& m = *impl_;
  if (C.empty()) return {};
  const int n = b_ * n_, c = static_cast<int>(C.size());
  std::size_t nnz = 0;
  for (const auto& col : C) nnz += col.size();
  cholmod_sparse* S = cholmod_allocate_sparse(n, c, nnz, 1, 1, 0, CHOLMOD_REAL, &m.common);
  if (!S) return Error{"out of memory"};
  auto* p = static_cast<int*>(S->p);
  auto* si = static_cast<int*>(S->i);
  auto* sx = static_cast<double*>(S->x);
  int k = 0;
  for (int j = 0; j < c; ++j) {
    p[j] = k;
    for (auto [row, v] : C[j]) {
      si[k] = row;
      sx[k++] = v;
    }
  }
  p[c] = k;
  int ok = 0;
  if (m.X) {
    auto* d = static_cast<double*>(m.DB->x);
    for (auto [row, v] : db) d[row] += v;
    ok = cholmod_updown_solve(downdate ? 0 : 1, S, m.L, m.X, m.DB, &m.common);
    for (auto [row, v] : db) d[row] = 0.0;  // (CHOLMOD clears what it used)
  } else {
    ok = cholmod_updown(downdate ? 0 : 1, S, m.L, &m.common);
  }
  cholmod_free_sparse(&S, &m.common);
  if (!ok || m.common.status != CHOLMOD_OK)
    return Error{"factor update failed (CHOLMOD status " + std::to_string(m.common.status) + ")"};
  if (injected_failure()) return Error{kInjected};
  return {};
}

BlockCholesky::LdlView BlockCholesky::ldl() const {
  const cholmod_factor* L = impl_->L;
  LdlView v;
  v.n = static_cast<int>(L->n);
  v.p = static_cast<const int*>(L->p);
  v.nz = static_cast<const int*>(L->nz);
  v.i = static_cast<const int*>(L->i);
  v.x = static_cast<const double*>(L->x);
  return v;
}

Eigen::MatrixXd BlockCholesky::dense() const {
  const int dim = b_ * n_;
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(dim, dim);
  const auto* p = static_cast<const int*>(impl_->A->p);
  const auto* ri = static_cast<const int*>(impl_->A->i);
  const auto* x = static_cast<const double*>(impl_->A->x);
  for (int c = 0; c < dim; ++c)
    for (int k = p[c]; k < p[c + 1]; ++k) D(ri[k], c) = D(c, ri[k]) = x[k];
  return D;
}

}  // namespace atnet::graph
