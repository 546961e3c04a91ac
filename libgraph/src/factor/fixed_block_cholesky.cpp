#include "factor/fixed_block_cholesky.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <thread>

#include "factor/small_cholesky.hpp"
#include "factor/ordering.hpp"
#include "factor/block_kernels.hpp"

namespace atnet::graph {

std::shared_ptr<const BlockPattern> BlockPattern::analyse(
    int blocks, const std::vector<std::pair<int, int>>& pairs) {
  return analyse(blocks, pairs, amd_order(blocks, pairs));
}

std::shared_ptr<const BlockPattern> BlockPattern::analyse(
    int blocks, const std::vector<std::pair<int, int>>& pairs, std::vector<int> order) {
  auto out = std::make_shared<BlockPattern>();
  BlockPattern& p = *out;
  const int n = blocks;
  p.blocks = blocks;
  p.order = std::move(order);
  p.pinv.assign(n, 0);
  for (int k = 0; k < n; ++k) p.pinv[p.order[k]] = k;

  // The upper triangle of P H Pᵀ by column: sorted, unique rows above the diagonal (bucketed
  // by column in one array, then each column sorted and its duplicates squeezed out).
  std::vector<int> fill(n + 1, 0);
  for (auto [i, j] : pairs)
    if (i != j) ++fill[std::max(p.pinv[i], p.pinv[j]) + 1];
  for (int k = 0; k < n; ++k) fill[k + 1] += fill[k];
  std::vector<int> rows(fill[n]);
  {
    std::vector<int> next(fill.begin(), fill.end() - 1);
    for (auto [i, j] : pairs) {
      if (i == j) continue;
      const int a = p.pinv[i], b = p.pinv[j];
      rows[next[std::max(a, b)]++] = std::min(a, b);
    }
  }
  p.a_start.assign(n + 1, 0);
  p.a_row.clear();
  p.a_row.reserve(rows.size());
  for (int k = 0; k < n; ++k) {
    const auto first = rows.begin() + fill[k], last = rows.begin() + fill[k + 1];
    std::sort(first, last);
    p.a_row.insert(p.a_row.end(), first, std::unique(first, last));
    p.a_start[k + 1] = static_cast<int>(p.a_row.size());
  }

  // The elimination tree (with path compression through `ancestor`).
  p.parent.assign(n, -1);
  std::vector<int>& parent = p.parent;
  std::vector<int> ancestor(n, -1);
  for (int k = 0; k < n; ++k) {
    for (int e = p.a_start[k]; e < p.a_start[k + 1]; ++e) {
      for (int i = p.a_row[e], next; i != -1 && i < k; i = next) {
        next = ancestor[i];
        ancestor[i] = k;
        if (next == -1) parent[i] = k;
      }
    }
  }

  // Row k of L is the union of the tree paths from each row of H's column k up to k; listing
  // each path from its top down gives an order in which every column follows those it needs.
  std::vector<int> mark(n, -1), path(n), stack(n), count(n, 0);
  p.r_start.assign(n + 1, 0);
  for (int k = 0; k < n; ++k) {
    mark[k] = k;
    int top = n;
    for (int e = p.a_start[k]; e < p.a_start[k + 1]; ++e) {
      int len = 0;
      for (int i = p.a_row[e]; mark[i] != k; i = parent[i]) {
        path[len++] = i;
        mark[i] = k;
      }
      while (len > 0) stack[--top] = path[--len];
    }
    for (int q = top; q < n; ++q) {
      p.r_col.push_back(stack[q]);
      ++count[stack[q]];
    }
    p.r_start[k + 1] = static_cast<int>(p.r_col.size());
  }
  p.l_start.assign(n + 1, 0);
  for (int i = 0; i < n; ++i) p.l_start[i + 1] = p.l_start[i] + count[i];
  p.l_row.resize(p.l_start[n]);
  p.r_pos.resize(p.r_col.size());
  std::vector<int> next(p.l_start.begin(), p.l_start.end() - 1);
  for (int k = 0; k < n; ++k) {
    for (int q = p.r_start[k]; q < p.r_start[k + 1]; ++q) {
      const int pos = next[p.r_col[q]]++;
      p.l_row[pos] = k;
      p.r_pos[q] = pos;
    }
  }
  // The cost of each row in block products (one per earlier entry of each column it touches).
  p.row_work.assign(n, 1.0);
  for (int k = 0; k < n; ++k)
    for (int q = p.r_start[k]; q < p.r_start[k + 1]; ++q)
      p.row_work[k] += 1.0 + (p.r_pos[q] - p.l_start[p.r_col[q]]);
  return out;
}

template <int B>
FixedBlockCholesky<B>::FixedBlockCholesky(int block_size, int blocks,
                                          const std::vector<std::pair<int, int>>& pairs)
    : FixedBlockCholesky(block_size, BlockPattern::analyse(blocks, pairs)) {}

template <int B>
FixedBlockCholesky<B>::FixedBlockCholesky(int block_size,
                                          std::shared_ptr<const BlockPattern> pattern)
    : s_(std::move(pattern)), n_(s_->blocks) {
  if (block_size != B) throw std::logic_error("FixedBlockCholesky: wrong block size");
  diag_.assign(n_, Block::Zero());
  a_.assign(s_->a_row.size(), Block::Zero());
  // (factorize() writes every block of L before reading it: no zeros first)
  l_.resize(s_->l_row.size());
  l_diag_.resize(n_);
  l_diag_inv_.resize(n_);
  work_.assign(n_, Block::Zero());
}

template <int B>
typename FixedBlockCholesky<B>::Slot FixedBlockCholesky<B>::slot(int i, int j) const {
  if (i < 0 || j < 0 || i >= n_ || j >= n_) throw std::logic_error("block out of range");
  const int a = s_->pinv[i], b = s_->pinv[j];
  if (a == b) return {-1 - a, false};
  const int col = std::max(a, b), row = std::min(a, b);
  const auto first = s_->a_row.begin() + s_->a_start[col],
             last = s_->a_row.begin() + s_->a_start[col + 1];
  const auto it = std::lower_bound(first, last, row);
  if (it == last || *it != row) throw std::logic_error("block not in the pattern");
  // The stored block is (row, col) of P H Pᵀ: H(i, j) itself when i comes first.
  return {static_cast<int>(it - s_->a_row.begin()), a > b};
}

template <int B>
void FixedBlockCholesky<B>::set_zero() {
  std::fill(diag_.begin(), diag_.end(), Block::Zero());
  std::fill(a_.begin(), a_.end(), Block::Zero());
}

template <int B>
void FixedBlockCholesky<B>::add(const Slot& s, const Block& M) {
  if (s.index < 0) {
    diag_[-1 - s.index] += M;  // only its upper triangle is read
  } else if (s.transposed) {
    a_[s.index] += M.transpose();
  } else {
    a_[s.index] += M;
  }
}

template <int B>
void FixedBlockCholesky<B>::add_diagonal(int k, double v) {
  diag_[s_->pinv[k / B]](k % B, k % B) += v;
}

template <int B>
double FixedBlockCholesky<B>::diagonal(int k) const {
  return diag_[s_->pinv[k / B]](k % B, k % B);
}

template <int B>
void FixedBlockCholesky<B>::set_threads(int threads, double min_work) {
  bins_.clear();
  top_.clear();
  double total = 0.0;
  for (double w : s_->row_work) total += w;
  if (threads <= 1 || n_ < 2 || total < min_work) return;
  // Subtree weights (a parent comes after its children) and each row's children, in one array
  // (child_start[k] .. child_start[k + 1]).
  std::vector<double> weight(s_->row_work);
  std::vector<int> roots, child_start(n_ + 1, 0), child(n_);
  for (int k = 0; k < n_; ++k) {
    if (s_->parent[k] >= 0) {
      weight[s_->parent[k]] += weight[k];
      ++child_start[s_->parent[k] + 1];
    } else {
      roots.push_back(k);
    }
  }
  for (int k = 0; k < n_; ++k) child_start[k + 1] += child_start[k];
  {
    std::vector<int> next(child_start.begin(), child_start.end() - 1);
    for (int k = 0; k < n_; ++k)
      if (s_->parent[k] >= 0) child[next[s_->parent[k]]++] = k;
  }
  auto children_of = [&](int k) {
    return std::pair{child.begin() + child_start[k], child.begin() + child_start[k + 1]};
  };
  // Peel the heaviest subtree off into the rows done last, one at a time, and spread the
  // remaining subtrees over the threads (largest first, onto the least loaded); keep the split
  // with the smallest critical path (the rows done last plus the most loaded thread).
  auto by_weight = [&](int a, int b) { return weight[a] < weight[b]; };
  std::vector<int> heap = roots, peeled, best_peeled, best_heap;
  std::make_heap(heap.begin(), heap.end(), by_weight);
  double peeled_work = 0.0, best = total;
  auto spread = [&](std::vector<int> subtrees, std::vector<std::vector<int>>* out) {
    std::sort(subtrees.begin(), subtrees.end(),
              [&](int a, int b) { return weight[a] > weight[b]; });
    std::vector<double> load(threads, 0.0);
    if (out) out->assign(threads, {});
    for (int s : subtrees) {
      const int t = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
      load[t] += weight[s];
      if (out) (*out)[t].push_back(s);
    }
    return *std::max_element(load.begin(), load.end());
  };
  for (int round = 0; round < 64 * threads && !heap.empty(); ++round) {
    const double cost = peeled_work + spread(heap, nullptr);
    if (cost < best) {
      best = cost;
      best_peeled = peeled;
      best_heap = heap;
    }
    std::pop_heap(heap.begin(), heap.end(), by_weight);
    const int s = heap.back();
    heap.pop_back();
    peeled.push_back(s);
    peeled_work += s_->row_work[s];
    for (auto [c, end] = children_of(s); c != end; ++c) {
      heap.push_back(*c);
      std::push_heap(heap.begin(), heap.end(), by_weight);
    }
  }
  if (best > 0.9 * total) return;  // not worth the threads
  std::vector<std::vector<int>> roots_of_bins;
  spread(best_heap, &roots_of_bins);
  for (const auto& subtree_roots : roots_of_bins) {
    std::vector<int> rows, stack(subtree_roots);
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      rows.push_back(k);
      const auto [first, last] = children_of(k);
      stack.insert(stack.end(), first, last);
    }
    std::sort(rows.begin(), rows.end());
    bins_.push_back(std::move(rows));
  }
  top_ = best_peeled;
  std::sort(top_.begin(), top_.end());
}

template <int B>
bool FixedBlockCholesky<B>::factor_row(int k) {
  // Row k touches the work blocks of its own pattern only, which lies in k's subtree: rows of
  // disjoint subtrees share nothing.
  std::vector<Block>& x = work_;
  for (int p = s_->a_start[k]; p < s_->a_start[k + 1]; ++p) x[s_->a_row[p]] = a_[p];
  Block D = diag_[k].template selfadjointView<Eigen::Upper>();
  for (int q = s_->r_start[k]; q < s_->r_start[k + 1]; ++q) {
    const int i = s_->r_col[q];
    // L_ii L_kiᵀ = x_i, where x_i is H(i, k) less what columns before i gave it.
    const Block LkiT = l_diag_inv_[i] * x[i];
    x[i].setZero();
    const int first = s_->l_start[i], count = s_->r_pos[q] - first;
    if (count > 0)  // x[l_row[p]] −= l_[p] LkiT over the entries of column i above row k
      detail::subtract_products<B>(x.data()->data(), s_->l_row.data() + first,
                                   l_[first].data(), count, LkiT.data());
    D.noalias() -= LkiT.transpose() * LkiT;
    l_[s_->r_pos[q]] = LkiT.transpose();
  }
  Block L;
  if (!atnet::detail::small_cholesky(D, L) || !L.allFinite())
    return false;  // (the work blocks are all zero again: row k is done)
  l_diag_inv_[k] = atnet::detail::small_lower_inverse(L);
  l_diag_[k] = L;
  return true;
}

template <int B>
Status FixedBlockCholesky<B>::factorize() {
  failed_block_ = -1;
  l_.resize(s_->l_row.size());  // (after release_factor_blocks())
  int failed = -1;  // the first row (in elimination order) whose pivot failed
  if (bins_.empty()) {
    for (int k = 0; k < n_ && failed < 0; ++k)
      if (!factor_row(k)) failed = k;
  } else {
    // Each thread stops at its first failure; the earliest of those is the row one thread
    // would have stopped at.
    std::vector<int> first(bins_.size(), -1);
    auto run = [&](std::size_t t) {
      for (int k : bins_[t])
        if (!factor_row(k)) {
          first[t] = k;
          return;
        }
    };
    std::vector<std::thread> pool;
    for (std::size_t t = 1; t < bins_.size(); ++t) pool.emplace_back(run, t);
    run(0);
    for (auto& th : pool) th.join();
    for (int f : first)
      if (f >= 0 && (failed < 0 || f < failed)) failed = f;
    for (std::size_t q = 0; q < top_.size() && failed < 0; ++q)
      if (!factor_row(top_[q])) failed = top_[q];
  }
  if (failed >= 0) {
    failed_block_ = s_->order[failed];
    return Error{"the normal equations are not positive definite at block " +
                 std::to_string(failed_block_)};
  }
  return {};
}

template <int B>
Eigen::MatrixXd FixedBlockCholesky<B>::solve(const Eigen::MatrixXd& rhs) const {
  using Vec = Eigen::Matrix<double, B, 1>;
  Eigen::MatrixXd out(rhs.rows(), rhs.cols());
  std::vector<Vec> y(n_);
  for (Eigen::Index c = 0; c < rhs.cols(); ++c) {
    for (int k = 0; k < n_; ++k) y[k] = rhs.col(c).template segment<B>(B * s_->order[k]);
    for (int i = 0; i < n_; ++i) {  // L z = y, by columns
      y[i] = l_diag_inv_[i] * y[i];
      for (int p = s_->l_start[i]; p < s_->l_start[i + 1]; ++p)
        y[s_->l_row[p]].noalias() -= l_[p] * y[i];
    }
    for (int i = n_ - 1; i >= 0; --i) {  // Lᵀ w = z
      Vec v = y[i];
      for (int p = s_->l_start[i]; p < s_->l_start[i + 1]; ++p)
        v.noalias() -= l_[p].transpose() * y[s_->l_row[p]];
      y[i] = l_diag_inv_[i].transpose() * v;
    }
    for (int k = 0; k < n_; ++k) out.col(c).template segment<B>(B * s_->order[k]) = y[k];
  }
  return out;
}

template <int B>
double FixedBlockCholesky<B>::factor_nonzeros() const {
  return static_cast<double>(n_) * B * (B + 1) / 2 + static_cast<double>(l_.size()) * B * B;
}

template class FixedBlockCholesky<2>;
template class FixedBlockCholesky<3>;
template class FixedBlockCholesky<4>;
template class FixedBlockCholesky<6>;

}  // namespace atnet::graph
