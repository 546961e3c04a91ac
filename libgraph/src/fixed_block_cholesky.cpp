#include "atnet/graph/fixed_block_cholesky.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <stdexcept>
#include <string>
#include <thread>

#include "atnet/graph/block_cholesky.hpp"

namespace atnet::graph {

template <int B>
FixedBlockCholesky<B>::FixedBlockCholesky(int block_size, int blocks,
                                          const std::vector<std::pair<int, int>>& pairs)
    : n_(blocks) {
  if (block_size != B) throw std::logic_error("FixedBlockCholesky: wrong block size");
  order_ = BlockCholesky::amd_order(n_, pairs);
  pinv_.assign(n_, 0);
  for (int k = 0; k < n_; ++k) pinv_[order_[k]] = k;

  // The upper triangle of P H Pᵀ by column: sorted, unique rows above the diagonal.
  std::vector<std::vector<int>> cols(n_);
  for (auto [i, j] : pairs) {
    if (i == j) continue;
    const int a = pinv_[i], b = pinv_[j];
    cols[std::max(a, b)].push_back(std::min(a, b));
  }
  a_start_.assign(n_ + 1, 0);
  for (int k = 0; k < n_; ++k) {
    auto& c = cols[k];
    std::sort(c.begin(), c.end());
    c.erase(std::unique(c.begin(), c.end()), c.end());
    a_start_[k + 1] = a_start_[k] + static_cast<int>(c.size());
  }
  a_row_.reserve(a_start_[n_]);
  for (const auto& c : cols) a_row_.insert(a_row_.end(), c.begin(), c.end());

  // The elimination tree (with path compression through `ancestor`).
  parent_.assign(n_, -1);
  std::vector<int>& parent = parent_;
  std::vector<int> ancestor(n_, -1);
  for (int k = 0; k < n_; ++k) {
    for (int p = a_start_[k]; p < a_start_[k + 1]; ++p) {
      for (int i = a_row_[p], next; i != -1 && i < k; i = next) {
        next = ancestor[i];
        ancestor[i] = k;
        if (next == -1) parent[i] = k;
      }
    }
  }

  // Row k of L is the union of the tree paths from each row of H's column k up to k; listing
  // each path from its top down gives an order in which every column follows those it needs.
  std::vector<int> mark(n_, -1), path(n_), stack(n_), count(n_, 0);
  r_start_.assign(n_ + 1, 0);
  for (int k = 0; k < n_; ++k) {
    mark[k] = k;
    int top = n_;
    for (int p = a_start_[k]; p < a_start_[k + 1]; ++p) {
      int len = 0;
      for (int i = a_row_[p]; mark[i] != k; i = parent[i]) {
        path[len++] = i;
        mark[i] = k;
      }
      while (len > 0) stack[--top] = path[--len];
    }
    for (int q = top; q < n_; ++q) {
      r_col_.push_back(stack[q]);
      ++count[stack[q]];
    }
    r_start_[k + 1] = static_cast<int>(r_col_.size());
  }
  l_start_.assign(n_ + 1, 0);
  for (int i = 0; i < n_; ++i) l_start_[i + 1] = l_start_[i] + count[i];
  l_row_.resize(l_start_[n_]);
  r_pos_.resize(r_col_.size());
  std::vector<int> next(l_start_.begin(), l_start_.end() - 1);
  for (int k = 0; k < n_; ++k) {
    for (int q = r_start_[k]; q < r_start_[k + 1]; ++q) {
      const int pos = next[r_col_[q]]++;
      l_row_[pos] = k;
      r_pos_[q] = pos;
    }
  }
  // The cost of each row in block products (one per earlier entry of each column it touches).
  row_work_.assign(n_, 1.0);
  for (int k = 0; k < n_; ++k)
    for (int q = r_start_[k]; q < r_start_[k + 1]; ++q)
      row_work_[k] += 1.0 + (r_pos_[q] - l_start_[r_col_[q]]);
  diag_.assign(n_, Block::Zero());
  a_.assign(a_row_.size(), Block::Zero());
  l_.assign(l_row_.size(), Block::Zero());
  l_diag_inv_.assign(n_, Block::Zero());
  work_.assign(n_, Block::Zero());
}

template <int B>
typename FixedBlockCholesky<B>::Slot FixedBlockCholesky<B>::slot(int i, int j) const {
  if (i < 0 || j < 0 || i >= n_ || j >= n_) throw std::logic_error("block out of range");
  const int a = pinv_[i], b = pinv_[j];
  if (a == b) return {-1 - a, false};
  const int col = std::max(a, b), row = std::min(a, b);
  const auto first = a_row_.begin() + a_start_[col], last = a_row_.begin() + a_start_[col + 1];
  const auto it = std::lower_bound(first, last, row);
  if (it == last || *it != row) throw std::logic_error("block not in the pattern");
  // The stored block is (row, col) of P H Pᵀ: H(i, j) itself when i comes first.
  return {static_cast<int>(it - a_row_.begin()), a > b};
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
  diag_[pinv_[k / B]](k % B, k % B) += v;
}

template <int B>
double FixedBlockCholesky<B>::diagonal(int k) const {
  return diag_[pinv_[k / B]](k % B, k % B);
}

template <int B>
void FixedBlockCholesky<B>::set_threads(int threads, double min_work) {
  bins_.clear();
  top_.clear();
  double total = 0.0;
  for (double w : row_work_) total += w;
  if (threads <= 1 || n_ < 2 || total < min_work) return;
  // Subtree weights (a parent comes after its children) and children lists.
  std::vector<double> weight(row_work_);
  std::vector<std::vector<int>> children(n_);
  std::vector<int> roots;
  for (int k = 0; k < n_; ++k) {
    if (parent_[k] >= 0) {
      weight[parent_[k]] += weight[k];
      children[parent_[k]].push_back(k);
    } else {
      roots.push_back(k);
    }
  }
  // Peel the heaviest subtree off into the rows done last, one at a time, and spread the
  // remaining subtrees over the threads (largest first, onto the least loaded); keep the split
  // with the smallest critical path (the rows done last plus the most loaded thread).
  auto by_weight = [&](int a, int b) { return weight[a] < weight[b]; };
  std::vector<int> heap = roots, peeled, best_peeled, best_heap;
  std::make_heap(heap.begin(), heap.end(), by_weight);
  double peeled_work = 0.0, best = total;
  auto spread = [&](std::vector<int> subtrees, std::vector<std::vector<int>>* out) {
    std::sort(subtrees.begin(), subtrees.end(), [&](int a, int b) { return weight[a] > weight[b]; });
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
    peeled_work += row_work_[s];
    for (int c : children[s]) {
      heap.push_back(c);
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
      stack.insert(stack.end(), children[k].begin(), children[k].end());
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
  for (int p = a_start_[k]; p < a_start_[k + 1]; ++p) x[a_row_[p]] = a_[p];
  Block D = diag_[k].template selfadjointView<Eigen::Upper>();
  for (int q = r_start_[k]; q < r_start_[k + 1]; ++q) {
    const int i = r_col_[q];
    // L_ii L_kiᵀ = x_i, where x_i is H(i, k) less what columns before i gave it.
    const Block LkiT = l_diag_inv_[i] * x[i];
    x[i].setZero();
    for (int p = l_start_[i]; p < r_pos_[q]; ++p) x[l_row_[p]].noalias() -= l_[p] * LkiT;
    D.noalias() -= LkiT.transpose() * LkiT;
    l_[r_pos_[q]] = LkiT.transpose();
  }
  Eigen::LLT<Block> llt(D);
  const Block L = llt.matrixL();
  if (llt.info() != Eigen::Success || !L.allFinite() || L.diagonal().minCoeff() <= 0.0)
    return false;  // (the work blocks are all zero again: row k is done)
  l_diag_inv_[k] = L.template triangularView<Eigen::Lower>().solve(Block::Identity());
  return true;
}

template <int B>
Status FixedBlockCholesky<B>::factorize() {
  failed_block_ = -1;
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
    failed_block_ = order_[failed];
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
    for (int k = 0; k < n_; ++k) y[k] = rhs.col(c).template segment<B>(B * order_[k]);
    for (int i = 0; i < n_; ++i) {  // L z = y, by columns
      y[i] = l_diag_inv_[i] * y[i];
      for (int p = l_start_[i]; p < l_start_[i + 1]; ++p) y[l_row_[p]].noalias() -= l_[p] * y[i];
    }
    for (int i = n_ - 1; i >= 0; --i) {  // Lᵀ w = z
      Vec v = y[i];
      for (int p = l_start_[i]; p < l_start_[i + 1]; ++p)
        v.noalias() -= l_[p].transpose() * y[l_row_[p]];
      y[i] = l_diag_inv_[i].transpose() * v;
    }
    for (int k = 0; k < n_; ++k) out.col(c).template segment<B>(B * order_[k]) = y[k];
  }
  return out;
}

template <int B>
double FixedBlockCholesky<B>::factor_nonzeros() const {
  return static_cast<double>(n_) * B * (B + 1) / 2 + static_cast<double>(l_.size()) * B * B;
}

template class FixedBlockCholesky<2>;
template class FixedBlockCholesky<3>;
template class FixedBlockCholesky<6>;

}  // namespace atnet::graph
