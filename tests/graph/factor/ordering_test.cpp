#include "factor/ordering.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>

#include "factor/fixed_block_cholesky.hpp"

namespace atnet::graph {
namespace {

bool is_permutation_of_blocks(std::vector<int> order, int n) {
  std::sort(order.begin(), order.end());
  std::vector<int> ids(n);
  std::iota(ids.begin(), ids.end(), 0);
  return order == ids;
}

// A star (block 0 coupled to every other): eliminating the hub first fills the whole matrix,
// last fills nothing. A minimum-degree order must take the leaves first.
TEST(Ordering, MinimumDegreeLeavesAStarsHubToTheEnd) {
  const int n = 30;
  std::vector<std::pair<int, int>> pairs;
  for (int k = 1; k < n; ++k) pairs.push_back({0, k});
  const std::vector<int> order = amd_order(n, pairs);
  ASSERT_TRUE(is_permutation_of_blocks(order, n));
  EXPECT_EQ(order.back(), 0);
  // The factor in that order has no fill: one block below the diagonal per AT.
  const auto p = BlockPattern::analyse(n, pairs, order);
  EXPECT_EQ(p->l_row.size(), pairs.size());
  // The natural order (hub first) fills the lower triangle of the leaves.
  std::vector<int> natural(n);
  std::iota(natural.begin(), natural.end(), 0);
  const auto q = BlockPattern::analyse(n, pairs, natural);
  EXPECT_EQ(q->l_row.size(), static_cast<std::size_t>(n * (n - 1) / 2));
}

TEST(Ordering, ConstrainedBlocksComeLast) {
  // A chain 0 - 1 - ... - 19 with a chord; blocks 3 and 7 asked to come after all others.
  const int n = 20;
  std::vector<std::pair<int, int>> pairs;
  for (int k = 0; k + 1 < n; ++k) pairs.push_back({k, k + 1});
  pairs.push_back({2, 15});
  const std::vector<int> order = amd_order(n, pairs, {3, 7});
  ASSERT_TRUE(is_permutation_of_blocks(order, n));
  std::vector<int> tail(order.end() - 2, order.end());
  std::sort(tail.begin(), tail.end());
  EXPECT_EQ(tail, (std::vector<int>{3, 7}));
}

TEST(Ordering, EmptyAndSingleBlockPatterns) {
  EXPECT_TRUE(amd_order(0, {}).empty());
  EXPECT_EQ(amd_order(1, {}), std::vector<int>{0});
}

}  // namespace
}  // namespace atnet::graph
