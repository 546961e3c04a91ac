#include "block_kernels.hpp"

// The kernels are cloned by the compiler for x86-64-v3 (AVX2, FMA) and the baseline, and the
// loader's resolver picks one per process (GNU ifunc); elsewhere one plain version. Every loop
// has a fixed length but the update's rank r, and the compiler unrolls and vectorises them.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define ATNET_CLONED __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define ATNET_CLONED
#endif

namespace atnet::graph::detail {
namespace {

// X −= A S: X is K × N, A is K × K and S is K × N, each stored by column; X shares no memory
// with A or S.
template <int K, int N>
[[gnu::always_inline]] inline void subtract_product(double* __restrict X, const double* A,
                                                    const double* S) {
#pragma GCC unroll 6
  for (int j = 0; j < N; ++j) {
#pragma GCC unroll 6
    for (int k = 0; k < K; ++k) {
      const double s = S[j * K + k];
#pragma GCC unroll 6
      for (int i = 0; i < K; ++i) X[j * K + i] -= A[k * K + i] * s;
    }
  }
}

// (Each column of X_t is kept in locals while the products are taken from it: in the form of
// subtract_product above, GCC does not vectorise this loop.)
template <int K>
[[gnu::always_inline]] inline void subtract_products_body(double* x, const int* rows,
                                                          const double* a, int count,
                                                          const double* m) {
  for (int t = 0; t < count; ++t) {
    double* C = x + static_cast<long>(rows[t]) * K * K;
    const double* A = a + static_cast<long>(t) * K * K;
#pragma GCC unroll 6
    for (int j = 0; j < K; ++j) {
      double c[K];
#pragma GCC unroll 6
      for (int i = 0; i < K; ++i) c[i] = C[j * K + i];
#pragma GCC unroll 6
      for (int k = 0; k < K; ++k) {
        const double s = m[j * K + k];
#pragma GCC unroll 6
        for (int i = 0; i < K; ++i) c[i] -= A[k * K + i] * s;
      }
#pragma GCC unroll 6
      for (int i = 0; i < K; ++i) C[j * K + i] = c[i];
    }
  }
}

template <int K, int R>
[[gnu::always_inline]] inline void apply_reflections_body(double* l, double* w, const int* rows,
                                                          int count, const double* u0,
                                                          const double* V, const double* UT,
                                                          const double* VT) {
  for (int t = 0; t < count; ++t) {
    double* __restrict L = l + static_cast<long>(t) * K * K;
    double* __restrict W = w + static_cast<long>(rows[t]) * K * K;
    double P[K * K];  // P = L diag(u0) + W V, by column
#pragma GCC unroll 6
    for (int c = 0; c < K; ++c) {
#pragma GCC unroll 6
      for (int i = 0; i < K; ++i) P[c * K + i] = L[c * K + i] * u0[c];
#pragma GCC unroll 6
      for (int e = 0; e < R; ++e) {
        const double v = V[c * R + e];
#pragma GCC unroll 6
        for (int i = 0; i < K; ++i) P[c * K + i] += W[e * K + i] * v;
      }
    }
    subtract_product<K, K>(L, P, UT);  // L −= P UT
    subtract_product<K, R>(W, P, VT);  // W −= P VT
  }
}

template <int K, int R>
void apply_reflections_rank(double* l, double* w, const int* rows, int count, const double* u0,
                            const double* V, const double* UT, const double* VT);


// One clone per block size and rank: with both fixed, every loop is unrolled and vectorised.
#define ATNET_REFLECTIONS(K, R)                                                                  \
  template <>                                                                                   \
  ATNET_CLONED void apply_reflections_rank<K, R>(double* l, double* w, const int* rows,          \
                                                 int count, const double* u0, const double* V,   \
                                                 const double* UT, const double* VT) {           \
    apply_reflections_body<K, R>(l, w, rows, count, u0, V, UT, VT);                              \
  }
ATNET_REFLECTIONS(2, 1)
ATNET_REFLECTIONS(2, 2)
ATNET_REFLECTIONS(3, 1)
ATNET_REFLECTIONS(3, 2)
ATNET_REFLECTIONS(3, 3)
ATNET_REFLECTIONS(6, 1)
ATNET_REFLECTIONS(6, 2)
ATNET_REFLECTIONS(6, 3)
ATNET_REFLECTIONS(6, 4)
ATNET_REFLECTIONS(6, 5)
ATNET_REFLECTIONS(6, 6)
#undef ATNET_REFLECTIONS

}  // namespace

#define ATNET_BLOCK_KERNELS(K)                                                                  \
  template <>                                                                                   \
  ATNET_CLONED void subtract_products<K>(double* x, const int* rows, const double* a, int count, \
                                         const double* m) {                                     \
    subtract_products_body<K>(x, rows, a, count, m);                                            \
  }
ATNET_BLOCK_KERNELS(2)
ATNET_BLOCK_KERNELS(3)
ATNET_BLOCK_KERNELS(6)
#undef ATNET_BLOCK_KERNELS

template <int K>
void apply_reflections(double* l, double* w, const int* rows, int count, int r, const double* u0,
                       const double* V, const double* UT, const double* VT) {
  switch (r) {
    case 1: return apply_reflections_rank<K, 1>(l, w, rows, count, u0, V, UT, VT);
    case 2: return apply_reflections_rank<K, (K >= 2 ? 2 : 1)>(l, w, rows, count, u0, V, UT, VT);
    default: break;
  }
  if constexpr (K >= 3) {
    if (r == 3) return apply_reflections_rank<K, 3>(l, w, rows, count, u0, V, UT, VT);
  }
  if constexpr (K == 6) {
    switch (r) {
      case 4: return apply_reflections_rank<6, 4>(l, w, rows, count, u0, V, UT, VT);
      case 5: return apply_reflections_rank<6, 5>(l, w, rows, count, u0, V, UT, VT);
      case 6: return apply_reflections_rank<6, 6>(l, w, rows, count, u0, V, UT, VT);
      default: break;
    }
  }
}
template void apply_reflections<2>(double*, double*, const int*, int, int, const double*,
                                   const double*, const double*, const double*);
template void apply_reflections<3>(double*, double*, const int*, int, int, const double*,
                                   const double*, const double*, const double*);
template void apply_reflections<6>(double*, double*, const int*, int, int, const double*,
                                   const double*, const double*, const double*);

}  // namespace atnet::graph::detail
