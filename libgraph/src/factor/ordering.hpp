/// @file
/// @brief (Internal, not installed.) Fill-reducing elimination orders of a block pattern
/// (SuiteSparse's AMD and CAMD), for the factors of the normal equations (FixedBlockCholesky, and the
/// recursive estimator's rebuilds).
#pragma once

#include <utility>
#include <vector>

namespace atnet::graph {

/// An elimination order (order[k]: the k-th block eliminated) of a symmetric matrix of `blocks`
/// × `blocks` blocks whose off-diagonal blocks are `pairs` (i ≠ j, either order, duplicates
/// allowed): approximate minimum degree, with the blocks in `last` constrained to come after
/// all others (CAMD). The identity order if SuiteSparse fails.
std::vector<int> amd_order(int blocks, const std::vector<std::pair<int, int>>& pairs,
                           const std::vector<int>& last = {});

}  // namespace atnet::graph
