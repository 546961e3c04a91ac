#include "atnet/graph/block_cholesky.hpp"

#include <cholmod.h>

#include <algorithm>
#include <numeric>
#include <stdexcept>

namespace atnet::graph {

struct BlockCholesky::Impl {
  cholmod_common common;
  cholmod_sparse* A = nullptr;
  cholmod_factor* L = nullptr;
  std::vector<std::vector<int>> column_blocks;  // per block column: sorted off-diagonal block rows
  std::vector<int> diag_index;                  // per scalar column: position of its diagonal
  std::vector<int> pinv;                        // per scalar row: its position in the factor
  bool simplicial = false;

  void analyze() {
    L = cholmod_analyze(A, &common);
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
                             const std::vector<std::pair<int, int>>& pairs)
    : impl_(std::make_unique<Impl>()), b_(block_size), n_(blocks) {
  Impl& m = *impl_;
  start_common(m.common);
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
