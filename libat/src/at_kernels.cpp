#include "at_kernels.hpp"

#include <cmath>

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#endif

// The merging kernels are cloned by the compiler for x86-64-v3 (AVX2, FMA) and the baseline, and
// the loader's resolver picks one per process (GNU ifunc); elsewhere one plain version. The
// reversal has a hand-vectorised AVX2 version, chosen at run time.
// (Not under ThreadSanitizer: the resolvers, instrumented, would run before its runtime is up.)
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(__SANITIZE_THREAD__)
#define ATNET_CLONED __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define ATNET_CLONED
#endif

namespace atnet::detail {
namespace {

// S = L D Lᵀ with L unit lower triangular: no square roots, one division per pivot, and the
// division is the only long-latency step between one pivot and the next (u = L D below the
// diagonal is formed without it). With W = L⁻¹ Ca and z = L⁻¹ d, S⁻¹ = L⁻ᵀ D⁻¹ L⁻¹ gives the
// step Ca S⁻¹ d = Wᵀ D⁻¹ z and Cm = Ca − Wᵀ D⁻¹ W. Every loop has a fixed trip count and is
// unrolled whole.
template <int N>
[[gnu::always_inline]] inline bool merge_body(const double* Ca, const double* Cb, const double* d,
                                              double* step, double* Cm) {
  double l[N][N];  // l[i][k] = L_ik for k < i
  double u[N][N];  // u[i][k] = L_ik D_k
  double inv[N];   // 1 / D_k
#pragma GCC unroll 6
  for (int j = 0; j < N; ++j) {
    const double sjj = Ca[j * N + j] + Cb[j * N + j];
    double p = sjj;
#pragma GCC unroll 6
    for (int k = 0; k < j; ++k) p -= l[j][k] * u[j][k];
    // A pivot of the matrix scaled to a unit diagonal is D_j / S_jj.
    if (!(sjj > 0.0) || !(p > 1e-12 * sjj) || !std::isfinite(p)) return false;
    inv[j] = 1.0 / p;
#pragma GCC unroll 6
    for (int i = j + 1; i < N; ++i) {
      double s = Ca[j * N + i] + Cb[j * N + i];
#pragma GCC unroll 6
      for (int k = 0; k < j; ++k) s -= l[i][k] * u[j][k];
      u[i][j] = s;
      l[i][j] = s * inv[j];
    }
  }
  // W = L⁻¹ Ca by rows (row i from the rows above it), z = L⁻¹ d; V = D⁻¹ W.
  double W[N][N], V[N][N], z[N];
#pragma GCC unroll 6
  for (int i = 0; i < N; ++i) {
    double zi = d[i];
#pragma GCC unroll 6
    for (int c = 0; c < N; ++c) W[i][c] = Ca[c * N + i];
#pragma GCC unroll 6
    for (int k = 0; k < i; ++k) {
      const double lik = l[i][k];
      zi -= lik * z[k];
#pragma GCC unroll 6
      for (int c = 0; c < N; ++c) W[i][c] -= lik * W[k][c];
    }
    z[i] = zi;
#pragma GCC unroll 6
    for (int c = 0; c < N; ++c) V[i][c] = W[i][c] * inv[i];
  }
#pragma GCC unroll 6
  for (int c = 0; c < N; ++c) {
    double s = 0.0;
#pragma GCC unroll 6
    for (int k = 0; k < N; ++k) s += V[k][c] * z[k];
    step[c] = s;
  }
#pragma GCC unroll 6
  for (int j = 0; j < N; ++j) {
#pragma GCC unroll 6
    for (int i = j; i < N; ++i) {
      double s = Ca[j * N + i];
#pragma GCC unroll 6
      for (int k = 0; k < N; ++k) s -= W[k][i] * V[k][j];
      Cm[j * N + i] = s;
      Cm[i * N + j] = s;
    }
  }
  return true;
}

// The reversal's covariance J C Jᵀ, J = −[[A, A T], [0, A]], rotating first: with A T Aᵀ = [u]×
// for u = A t, J C Jᵀ = G (Ã C Ãᵀ) Gᵀ where Ã = diag(A, A) and G = [[I, [u]×], [0, I]]. With P̃,
// Q̃, S̃ the rotated blocks of C and X = Q̃ + [u]× S̃, the result is
// [[P̃ + [u]× Q̃ᵀ + X [u]×ᵀ, X], [Xᵀ, S̃]]: three congruences and products with the skew matrix.
// A = Rᵀ by rows, u = A t; the portable version.
void reverse3_plain_rotated(const double A[3][3], const double u[3], const double* C, double* out) {
  auto cong = [&A](const double* Cb, double M[3][3]) {  // A M Aᵀ of the block at Cb
    double AM[3][3];
    for (int r = 0; r < 3; ++r)
      for (int l = 0; l < 3; ++l)
        AM[r][l] = A[r][0] * Cb[l * 6] + A[r][1] * Cb[l * 6 + 1] + A[r][2] * Cb[l * 6 + 2];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) M[r][c] = AM[r][0] * A[c][0] + AM[r][1] * A[c][1] + AM[r][2] * A[c][2];
  };
  double P[3][3], Q[3][3], S[3][3], X[3][3];
  cong(C, P);
  cong(C + 18, Q);
  cong(C + 21, S);
  for (int r = 0; r < 3; ++r) {
    const int r1 = (r + 1) % 3, r2 = (r + 2) % 3;
    for (int c = 0; c < 3; ++c) X[r][c] = Q[r][c] + u[r1] * S[r2][c] - u[r2] * S[r1][c];
  }
  for (int r = 0; r < 3; ++r) {
    const int r1 = (r + 1) % 3, r2 = (r + 2) % 3;
    for (int c = 0; c < 3; ++c) {
      const int c1 = (c + 1) % 3, c2 = (c + 2) % 3;
      out[c * 6 + r] = P[r][c] + (u[r1] * Q[c][r2] - u[r2] * Q[c][r1]) +
                       (u[c1] * X[r][c2] - u[c2] * X[r][c1]);
      out[(c + 3) * 6 + r] = X[r][c];
      out[r * 6 + c + 3] = X[r][c];
      out[(c + 3) * 6 + r + 3] = S[r][c];
    }
  }
}

#if defined(__GNUC__) && defined(__x86_64__)
#define ATNET_HAVE_AVX2_KERNEL 1
// (A M Aᵀ) column c = Σ_l (A M)_l A(c, l), (A M) column l = Σ_k a_k M(k, l), for the block M of
// C at Cb (a_k: column k of A).
__attribute__((target("avx2,fma"))) inline void congruence_avx2(__m256d a0, __m256d a1,
                                                                __m256d a2, const double A[3][3],
                                                                const double* Cb, __m256d M[3]) {
  __m256d am[3];
  for (int l = 0; l < 3; ++l) {
    __m256d v = _mm256_mul_pd(a0, _mm256_broadcast_sd(Cb + l * 6));
    v = _mm256_fmadd_pd(a1, _mm256_broadcast_sd(Cb + l * 6 + 1), v);
    am[l] = _mm256_fmadd_pd(a2, _mm256_broadcast_sd(Cb + l * 6 + 2), v);
  }
  for (int c = 0; c < 3; ++c) {
    __m256d v = _mm256_mul_pd(am[0], _mm256_broadcast_sd(&A[c][0]));
    v = _mm256_fmadd_pd(am[1], _mm256_broadcast_sd(&A[c][1]), v);
    M[c] = _mm256_fmadd_pd(am[2], _mm256_broadcast_sd(&A[c][2]), v);
  }
}

// The same with AVX2 and FMA: a column of a 3 × 3 block in lanes 0–2 of a register, every
// scalar factor broadcast from memory.
__attribute__((target("avx2,fma"))) void reverse3_avx2_rotated(const double A[3][3],
                                                               const double u[3], const double* C,
                                                               double* out) {
  const __m256d a0 = _mm256_setr_pd(A[0][0], A[1][0], A[2][0], 0.0);
  const __m256d a1 = _mm256_setr_pd(A[0][1], A[1][1], A[2][1], 0.0);
  const __m256d a2 = _mm256_setr_pd(A[0][2], A[1][2], A[2][2], 0.0);
  __m256d P[3], Q[3], S[3], X[3];
  congruence_avx2(a0, a1, a2, A, C, P);
  congruence_avx2(a0, a1, a2, A, C + 18, Q);
  congruence_avx2(a0, a1, a2, A, C + 21, S);
  alignas(32) double q[3][4], sm[3][4], x[3][4];
  for (int c = 0; c < 3; ++c) {
    _mm256_store_pd(q[c], Q[c]);
    _mm256_store_pd(sm[c], S[c]);
  }
  // Columns of [u]×: (0, u2, −u1), (−u2, 0, u0), (u1, −u0, 0); its rows for X [u]×ᵀ.
  const __m256d w0 = _mm256_setr_pd(0.0, u[2], -u[1], 0.0);
  const __m256d w1 = _mm256_setr_pd(-u[2], 0.0, u[0], 0.0);
  const __m256d w2 = _mm256_setr_pd(u[1], -u[0], 0.0, 0.0);
  const double ux[3][3] = {{0.0, -u[2], u[1]}, {u[2], 0.0, -u[0]}, {-u[1], u[0], 0.0}};
  for (int c = 0; c < 3; ++c) {  // X = Q̃ + [u]× S̃
    __m256d v = _mm256_fmadd_pd(w0, _mm256_broadcast_sd(&sm[c][0]), Q[c]);
    v = _mm256_fmadd_pd(w1, _mm256_broadcast_sd(&sm[c][1]), v);
    X[c] = _mm256_fmadd_pd(w2, _mm256_broadcast_sd(&sm[c][2]), v);
    _mm256_store_pd(x[c], X[c]);
  }
  // Column c of the (symmetric) result is [TL_c; row c of X] for c < 3 and [X_c; S̃_c] after:
  // twelve stores of four lanes in increasing address order, each one's spare lane overwritten
  // by the next (the last, at the end of the matrix, masked).
  for (int c = 0; c < 3; ++c) {  // P̃ + [u]× Q̃ᵀ + X [u]×ᵀ, column c
    __m256d v = _mm256_fmadd_pd(w0, _mm256_broadcast_sd(&q[0][c]), P[c]);
    v = _mm256_fmadd_pd(w1, _mm256_broadcast_sd(&q[1][c]), v);
    v = _mm256_fmadd_pd(w2, _mm256_broadcast_sd(&q[2][c]), v);
    v = _mm256_fmadd_pd(X[0], _mm256_broadcast_sd(&ux[c][0]), v);
    v = _mm256_fmadd_pd(X[1], _mm256_broadcast_sd(&ux[c][1]), v);
    v = _mm256_fmadd_pd(X[2], _mm256_broadcast_sd(&ux[c][2]), v);
    _mm256_storeu_pd(out + c * 6, v);
    _mm256_storeu_pd(out + c * 6 + 3, _mm256_setr_pd(x[0][c], x[1][c], x[2][c], 0.0));
  }
  for (int c = 0; c < 3; ++c) {
    _mm256_storeu_pd(out + (c + 3) * 6, X[c]);
    if (c < 2) {
      _mm256_storeu_pd(out + (c + 3) * 6 + 3, S[c]);
    } else {
      _mm256_maskstore_pd(out + 33, _mm256_setr_epi64x(-1, -1, -1, 0), S[c]);
    }
  }
}
#endif

}  // namespace

ATNET_CLONED bool merge_kernel3(const double* Ca, const double* Cb, const double* d, double* step,
                                double* Cm) {
  return merge_body<3>(Ca, Cb, d, step, Cm);
}

ATNET_CLONED bool merge_kernel6(const double* Ca, const double* Cb, const double* d, double* step,
                                double* Cm) {
  return merge_body<6>(Ca, Cb, d, step, Cm);
}

namespace {

// A = Rᵀ by rows (R stored by column) and u = A t.
void rotated_inputs(const double* R, const double* t, double A[3][3], double u[3]) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) A[r][c] = R[r * 3 + c];
  for (int r = 0; r < 3; ++r) u[r] = A[r][0] * t[0] + A[r][1] * t[1] + A[r][2] * t[2];
}

}  // namespace

void reverse3_covariance_plain(const double* R, const double* t, const double* C, double* out) {
  double A[3][3], u[3];
  rotated_inputs(R, t, A, u);
  reverse3_plain_rotated(A, u, C, out);
}

#ifdef ATNET_HAVE_AVX2_KERNEL
const bool g_avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
const bool g_avx2 = false;
#endif

bool reverse3_covariance_avx2(const double* R, const double* t, const double* C, double* out) {
#ifdef ATNET_HAVE_AVX2_KERNEL
  if (g_avx2) {
    double A[3][3], u[3];
    rotated_inputs(R, t, A, u);
    reverse3_avx2_rotated(A, u, C, out);
    return true;
  }
#endif
  (void)R, (void)t, (void)C, (void)out;
  return false;
}

void reverse3_covariance(const double* R, const double* t, const double* C, double* out,
                         double* reversed_t) {
  double A[3][3], u[3];
  rotated_inputs(R, t, A, u);
  for (int k = 0; k < 3; ++k) reversed_t[k] = -u[k];  // the reversed AT's translation −Rᵀ t
#ifdef ATNET_HAVE_AVX2_KERNEL
  if (g_avx2) return reverse3_avx2_rotated(A, u, C, out);
#endif
  reverse3_plain_rotated(A, u, C, out);
}

}  // namespace atnet::detail
