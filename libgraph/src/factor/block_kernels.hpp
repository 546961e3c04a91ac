// Internal to libgraph: the two innermost loops of the block factorisations on fixed-size
// K × K blocks stored by column (as Eigen stores them), on plain arrays of doubles so that each
// has versions for processors with AVX2 and FMA beside the baseline x86-64 ones, chosen once
// per process. The rest of the library is built for the baseline, where Eigen's products of
// small fixed-size blocks use two-lane vectors.
#pragma once

namespace atnet::graph::detail {

/// For t < count: X_{rows[t]} −= A_t M, where X_b is the block at x + b·K², A_t the block at
/// a + t·K² and M one block (an up-looking Cholesky's row update, FixedBlockCholesky).
template <int K>
void subtract_products(double* x, const int* rows, const double* a, int count, const double* m);

/// The product Q = I − Y T Yᵀ of a column's Householder reflections, Y = [diag(u0); V], applied
/// from the right to every row block [L_t  W_{rows[t]}] below the pivot (IncrementalCholesky's
/// update): with P = L_t diag(u0) + W V, L_t −= P UT and W −= P VT, where UT = T diag(u0) and
/// VT = T Vᵀ. L_t is the block at l + t·K²; W_b the first r columns of the block at w + b·K²;
/// V is r × K, VT is K × r and UT K × K, each stored by column.
template <int K>
void apply_reflections(double* l, double* w, const int* rows, int count, int r, const double* u0,
                       const double* V, const double* UT, const double* VT);

/// Test seam (process-wide): with `portable` true the kernels above take their portable
/// versions even where the processor has AVX2 and FMA. Returns whether it has them.
bool force_portable_block_kernels_for_testing(bool portable);

}  // namespace atnet::graph::detail
