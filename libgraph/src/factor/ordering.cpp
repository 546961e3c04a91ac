#include "factor/ordering.hpp"

#include <cholmod.h>

#include <algorithm>
#include <numeric>

namespace atnet::graph {
namespace {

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

std::vector<int> amd_order(int blocks, const std::vector<std::pair<int, int>>& pairs,
                           const std::vector<int>& last) {
  std::vector<int> order(blocks);
  if (blocks == 0) return order;
  cholmod_common c;
  cholmod_start(&c);
  c.print = 0;
  c.error_handler = nullptr;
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

}  // namespace atnet::graph
