// Internal to libat: the arithmetic of merging (Eqs. 8–10) and of the 3-D reversal's covariance
// (Eq. 6) on plain arrays of doubles, so that each is compiled twice — for the baseline x86-64
// and for processors with AVX2 and FMA (x86-64-v3), chosen once at load time — without giving
// Eigen's types a second, incompatible alignment. Matrices are N × N, stored by column as Eigen
// stores them; symmetric inputs are read whole.
#pragma once

namespace atnet::detail {

/// With S = Ca + Cb = L D Lᵀ (L unit lower triangular), W = L⁻¹ Ca and z = L⁻¹ d:
/// step = Wᵀ D⁻¹ z (the gain times the innovation d) and Cm = Ca − Wᵀ D⁻¹ W (exactly
/// symmetric). False, with nothing written, when S is not positive definite after scaling to a
/// unit diagonal (a pivot D_jj ≤ 1e-12 S_jj: a component both ATs claim to know exactly) or not
/// finite.
bool merge_kernel3(const double* Ca, const double* Cb, const double* d, double* step, double* Cm);
bool merge_kernel6(const double* Ca, const double* Cb, const double* d, double* step, double* Cm);

/// The covariance of a reversed 3-D AT: J C Jᵀ with J = −[[A, A T], [0, A]], A = Rᵀ (R given
/// by column) and T = [t]×, for C (6 × 6) in (translation, rotation) order.
/// The AVX2/FMA version where the processor has it, else the portable one; also the reversed
/// AT's translation −Rᵀ t (`reversed_t`).
void reverse3_covariance(const double* R, const double* t, const double* C, double* out,
                         double* reversed_t);
/// Each version by itself (tests): the AVX2 one returns false, writing nothing, without AVX2.
void reverse3_covariance_plain(const double* R, const double* t, const double* C, double* out);
bool reverse3_covariance_avx2(const double* R, const double* t, const double* C, double* out);

}  // namespace atnet::detail
