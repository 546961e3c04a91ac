/// @file
/// @brief Internal to the libraries (namespace detail): the Cholesky factor of a small
/// fixed-size symmetric matrix and triangular solves with it, as plain loops the compiler
/// unrolls. Eigen's general triangular solver packs its operands as for large matrices, which
/// at these sizes (2 to 6) costs more than the arithmetic.
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace atnet::detail {

// S = L Lᵀ from S's lower triangle; false when a pivot is not positive (or not finite).
template <int N>
bool small_cholesky(const Eigen::Matrix<double, N, N>& S, Eigen::Matrix<double, N, N>& L) {
  L.setZero();
  for (int j = 0; j < N; ++j) {
    double d = S(j, j);
    for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
    if (!(d > 0.0)) return false;
    const double ljj = std::sqrt(d);
    L(j, j) = ljj;
    for (int i = j + 1; i < N; ++i) {
      double s = S(i, j);
      for (int k = 0; k < j; ++k) s -= L(i, k) * L(j, k);
      L(i, j) = s / ljj;
    }
  }
  return true;
}

// X ← L⁻¹ X for lower-triangular L.
template <int N, int K>
void small_forward_solve(const Eigen::Matrix<double, N, N>& L, Eigen::Matrix<double, N, K>& X) {
  for (int i = 0; i < N; ++i) {
    for (int k = 0; k < i; ++k) X.row(i) -= L(i, k) * X.row(k);
    X.row(i) /= L(i, i);
  }
}

// L⁻¹ for lower-triangular L (lower-triangular).
template <int N>
Eigen::Matrix<double, N, N> small_lower_inverse(const Eigen::Matrix<double, N, N>& L) {
  Eigen::Matrix<double, N, N> X = Eigen::Matrix<double, N, N>::Identity();
  small_forward_solve(L, X);
  return X;
}

}  // namespace atnet::detail
