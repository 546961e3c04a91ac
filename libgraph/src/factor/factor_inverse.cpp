#include "factor/factor_inverse.hpp"

#include <stdexcept>

#include "factor/path_solve.hpp"

namespace atnet::graph::detail {
namespace {

template <int K>
class FactorInverseOf final : public FactorInverse {
 public:
  using Block = Eigen::Matrix<double, K, K>;

  explicit FactorInverseOf(FixedBlockCholesky<K> L) : L_(std::move(L)), p_(*L_.pattern()) {}

  int block_size() const override { return K; }
  double factor_nonzeros() const override { return L_.factor_nonzeros(); }
  bool has_subset() const override { return !z_diag_.empty() || p_.blocks == 0; }

  Eigen::MatrixXd block(int u, int v, Cache& cache) const override {
    const int pu = p_.pinv[u], pv = p_.pinv[v];
    if (!z_diag_.empty()) {
      if (pu == pv) return z_diag_[pu];
      // Z(r, c) with r > c is stored in column c, at row r.
      const int r = std::max(pu, pv), c = std::min(pu, pv);
      const int* first = p_.l_row.data() + p_.l_start[c];
      const int* last = p_.l_row.data() + p_.l_start[c + 1];
      const int* it = std::lower_bound(first, last, r);
      if (it != last && *it == r) {
        const Block& zrc = z_[p_.l_start[c] + (it - first)];
        if (pu > pv) return zrc;
        return zrc.transpose();
      }
    }
    const Solved& a = solved(pu, cache);
    const Solved& b = solved(pv, cache);
    // Both paths increase to the root; they run together once they meet.
    Block s = Block::Zero();
    std::size_t i = 0, j = 0;
    while (i < a.path.size() && j < b.path.size()) {
      if (a.path[i] == b.path[j]) {
        s.noalias() += Eigen::Map<const Block>(&a.w[K * K * i]).transpose() *
                       Eigen::Map<const Block>(&b.w[K * K * j]);
        ++i, ++j;
      } else if (a.path[i] < b.path[j]) {
        ++i;
      } else {
        ++j;
      }
    }
    return s;
  }

  void compute_subset() override {
    if (has_subset()) return;
    const int n = p_.blocks;
    z_.assign(p_.l_row.size(), Block::Zero());
    std::vector<Block> z_diag(n), Y, acc;
    const Block* l = L_.factor_blocks();
    for (int k = n - 1; k >= 0; --k) {
      const int s = p_.l_start[k], r = p_.l_start[k + 1] - s;
      const int* R = p_.l_row.data() + s;
      const Block& Linv = L_.factor_diagonal_inverse(k);
      Y.resize(r);
      acc.assign(r, Block::Zero());
      for (int t = 0; t < r; ++t) Y[t].noalias() = l[s + t] * Linv;
      // acc_t = Σ_u Z(R_t, R_u) Y_u, reading column R_u of Z: its diagonal, and its rows R_t
      // (t > u), found by one merge with R (a subset of that column's rows).
      for (int u = 0; u < r; ++u) {
        const int c = R[u];
        acc[u].noalias() += z_diag[c] * Y[u];
        int q = p_.l_start[c];
        const int end = p_.l_start[c + 1];
        for (int t = u + 1; t < r; ++t) {
          while (q < end && p_.l_row[q] < R[t]) ++q;
          if (q == end || p_.l_row[q] != R[t])
            throw std::logic_error("FactorInverse: the factor's pattern is not filled");
          const Block& ztu = z_[q];  // Z(R_t, R_u)
          acc[t].noalias() += ztu * Y[u];
          acc[u].noalias() += ztu.transpose() * Y[t];
        }
      }
      Block zkk = Linv.transpose() * Linv;
      for (int t = 0; t < r; ++t) {
        z_[s + t] = -acc[t];
        zkk.noalias() += acc[t].transpose() * Y[t];  // − Z_{R_t k}ᵀ Y_t
      }
      z_diag[k] = 0.5 * (zkk + zkk.transpose());
    }
    z_diag_ = std::move(z_diag);
  }

 private:
  FixedBlockCholesky<K> L_;
  const BlockPattern& p_;
  std::vector<Block> z_diag_, z_;  // Z = (P H Pᵀ)⁻¹ on L's pattern, once computed

  // The factor's columns as path_solve.hpp reads them.
  struct Columns {
    int n;
    const FactorInverseOf* f;
    int parent(int j) const { return f->p_.parent[j]; }
    const Block& diagonal(int j) const { return f->L_.factor_diagonal(j); }
    int below(int j) const { return f->p_.l_start[j + 1] - f->p_.l_start[j]; }
    const int* rows(int j) const { return f->p_.l_row.data() + f->p_.l_start[j]; }
    const Block* blocks(int j) const { return f->L_.factor_blocks() + f->p_.l_start[j]; }
  };

  const Solved& solved(int column, Cache& cache) const {
    if (auto it = cache.solved.find(column); it != cache.solved.end()) return it->second;
    const Columns L{p_.blocks, this};
    const std::vector<int> starts = {column};
    Solved out;
    out.path = etree_paths(L, starts, cache.mark);
    std::vector<double>& wide = cache.wide;
    forward_block_paths<K>(L, starts, out.path, wide);
    out.w.resize(static_cast<std::size_t>(K) * K * out.path.size());
    for (std::size_t t = 0; t < out.path.size(); ++t) {
      double* wj = &wide[static_cast<std::size_t>(K) * K * out.path[t]];
      std::copy(wj, wj + K * K, &out.w[K * K * t]);
      std::fill(wj, wj + K * K, 0.0);
    }
    return cache.solved.emplace(column, std::move(out)).first->second;
  }
};

}  // namespace

template <int K>
std::unique_ptr<FactorInverse> FactorInverse::of(FixedBlockCholesky<K> factored) {
  return std::make_unique<FactorInverseOf<K>>(std::move(factored));
}

template std::unique_ptr<FactorInverse> FactorInverse::of(FixedBlockCholesky<2>);
template std::unique_ptr<FactorInverse> FactorInverse::of(FixedBlockCholesky<3>);
template std::unique_ptr<FactorInverse> FactorInverse::of(FixedBlockCholesky<6>);

}  // namespace atnet::graph::detail
