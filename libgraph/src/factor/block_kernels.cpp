#include "factor/block_kernels.hpp"

#include <atomic>
#include <type_traits>

// The portable kernels are cloned by the compiler for x86-64-v3 (AVX2, FMA) and the baseline,
// and the loader's resolver picks one per process (GNU ifunc); elsewhere one plain version.
// Every loop has a fixed length (the block size and the update's rank are template
// parameters), and the compiler unrolls and vectorises them. Blocks of 3 and 6 also have
// versions written by hand for AVX2 and FMA, chosen at run time.
// (Not under ThreadSanitizer: the resolvers, instrumented, would run before its runtime is up.)
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(__SANITIZE_THREAD__)
#define ATNET_CLONED __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define ATNET_CLONED
#endif

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#define ATNET_HAVE_AVX2_BLOCKS 1
#endif

namespace atnet::graph::detail {
namespace {

#ifdef ATNET_HAVE_AVX2_BLOCKS
// The versions by hand, chosen at run time (the compiler's own vectorisation of the portable
// loops below permutes lanes).
const bool g_has_avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
std::atomic<bool> g_portable{false};  // the test seam
bool avx2() { return g_has_avx2 && !g_portable.load(std::memory_order_relaxed); }

// Blocks of 6: a column of six in a four-lane and a two-lane register, so that no lane is
// wasted or shuffled. X −= A S for X 6 × n, A 6 × 6, S 6 × n (by column; X shares no memory
// with A or S): A's columns stay in registers, each column of X takes six fused multiply-adds
// per half.
__attribute__((target("avx2,fma"))) inline void subtract_product6_avx2(double* X, const double* A,
                                                                     const double* S, int n) {
  __m256d lo[6];
  __m128d hi[6];
  for (int k = 0; k < 6; ++k) {
    lo[k] = _mm256_loadu_pd(A + 6 * k);
    hi[k] = _mm_loadu_pd(A + 6 * k + 4);
  }
  for (int j = 0; j < n; ++j) {
    __m256d xl = _mm256_loadu_pd(X + 6 * j);
    __m128d xh = _mm_loadu_pd(X + 6 * j + 4);
    for (int k = 0; k < 6; ++k) {
      const double s = S[6 * j + k];
      xl = _mm256_fnmadd_pd(lo[k], _mm256_set1_pd(s), xl);
      xh = _mm_fnmadd_pd(hi[k], _mm_set1_pd(s), xh);
    }
    _mm256_storeu_pd(X + 6 * j, xl);
    _mm_storeu_pd(X + 6 * j + 4, xh);
  }
}

__attribute__((target("avx2,fma"))) void subtract_products6_avx2(double* x, const int* rows,
                                                               const double* a, int count,
                                                               const double* m) {
  for (int t = 0; t < count; ++t)
    subtract_product6_avx2(x + static_cast<long>(rows[t]) * 36, a + static_cast<long>(t) * 36, m, 6);
}

// Blocks of 3 (nine doubles): a column in lanes 0–2, every access a whole four-lane one inside
// the block. Columns 0 and 1 are read at offsets 0 and 3 (lane 3 is the next column's first
// entry, unused); column 2 at offset 5, moved down a lane. Written back in increasing order,
// so that each store's spare lane is overwritten by the next, the last one at offset 5 with
// column 1's last entry in its lane 0 (masked stores are slow on some processors).
__attribute__((target("avx2,fma"))) inline void load_block3(const double* B, __m256d c[3]) {
  c[0] = _mm256_loadu_pd(B);
  c[1] = _mm256_loadu_pd(B + 3);
  c[2] = _mm256_permute4x64_pd(_mm256_loadu_pd(B + 5), _MM_SHUFFLE(3, 3, 2, 1));
}

__attribute__((target("avx2,fma"))) inline void store_block3(double* B, const __m256d c[3]) {
  _mm256_storeu_pd(B, c[0]);
  _mm256_storeu_pd(B + 3, c[1]);
  const __m256d up = _mm256_permute4x64_pd(c[2], _MM_SHUFFLE(2, 1, 0, 0));  // (·, c0, c1, c2)
  const __m256d last1 = _mm256_permute4x64_pd(c[1], _MM_SHUFFLE(2, 2, 2, 2));
  _mm256_storeu_pd(B + 5, _mm256_blend_pd(up, last1, 0x1));
}

// x −= a S on columns in registers: x has n columns, a three, S is 3 × n (by column).
__attribute__((target("avx2,fma"))) inline void subtract_columns3(__m256d* x, int n,
                                                                const __m256d a[3],
                                                                const double* S) {
  for (int j = 0; j < n; ++j)
    for (int k = 0; k < 3; ++k) x[j] = _mm256_fnmadd_pd(a[k], _mm256_broadcast_sd(S + 3 * j + k), x[j]);
}

// X −= A S for X 3 × 3, A 3 × 3, S 3 × 3 (by column; X shares no memory with A or S).
__attribute__((target("avx2,fma"))) inline void subtract_product3_avx2(double* X, const double* A,
                                                                     const double* S) {
  __m256d a[3], x[3];
  load_block3(A, a);
  load_block3(X, x);
  subtract_columns3(x, 3, a, S);
  store_block3(X, x);
}

__attribute__((target("avx2,fma"))) void subtract_products3_avx2(double* x, const int* rows,
                                                               const double* a, int count,
                                                               const double* m) {
  for (int t = 0; t < count; ++t)
    subtract_product3_avx2(x + static_cast<long>(rows[t]) * 9, a + static_cast<long>(t) * 9, m);
}

// apply_reflections for K = 3 (W's first R columns are used; its others are left as they are).
template <int R>
__attribute__((target("avx2,fma"))) void apply_reflections3_avx2(double* l, double* w,
                                                               const int* rows, int count,
                                                               const double* u0, const double* V,
                                                               const double* UT,
                                                               const double* VT) {
  for (int t = 0; t < count; ++t) {
    double* L = l + static_cast<long>(t) * 9;
    double* W = w + static_cast<long>(rows[t]) * 9;
    __m256d lc[3], wc[3], p[3];
    load_block3(L, lc);
    load_block3(W, wc);
    for (int c = 0; c < 3; ++c) {  // P = L diag(u0) + W V
      p[c] = _mm256_mul_pd(lc[c], _mm256_broadcast_sd(u0 + c));
      for (int e = 0; e < R; ++e) p[c] = _mm256_fmadd_pd(wc[e], _mm256_broadcast_sd(V + c * R + e), p[c]);
    }
    subtract_columns3(lc, 3, p, UT);  // L −= P UT
    subtract_columns3(wc, R, p, VT);  // W −= P VT
    store_block3(L, lc);
    store_block3(W, wc);
  }
}

// apply_reflections for K = 6 and rank R: P's columns from W's (kept in registers), then the two
// products.
template <int R>
__attribute__((target("avx2,fma"))) void apply_reflections6_avx2(double* l, double* w,
                                                               const int* rows, int count,
                                                               const double* u0, const double* V,
                                                               const double* UT,
                                                               const double* VT) {
  double P[36];
  for (int t = 0; t < count; ++t) {
    double* L = l + static_cast<long>(t) * 36;
    double* W = w + static_cast<long>(rows[t]) * 36;
    __m256d wl[R];
    __m128d wh[R];
    for (int e = 0; e < R; ++e) {
      wl[e] = _mm256_loadu_pd(W + 6 * e);
      wh[e] = _mm_loadu_pd(W + 6 * e + 4);
    }
    for (int c = 0; c < 6; ++c) {
      __m256d pl = _mm256_mul_pd(_mm256_loadu_pd(L + 6 * c), _mm256_set1_pd(u0[c]));
      __m128d ph = _mm_mul_pd(_mm_loadu_pd(L + 6 * c + 4), _mm_set1_pd(u0[c]));
      for (int e = 0; e < R; ++e) {
        const double v = V[c * R + e];
        pl = _mm256_fmadd_pd(wl[e], _mm256_set1_pd(v), pl);
        ph = _mm_fmadd_pd(wh[e], _mm_set1_pd(v), ph);
      }
      _mm256_storeu_pd(P + 6 * c, pl);
      _mm_storeu_pd(P + 6 * c + 4, ph);
    }
    subtract_product6_avx2(L, P, UT, 6);  // L −= P UT
    subtract_product6_avx2(W, P, VT, R);  // W −= P VT
  }
}
#endif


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

template <int K>
void subtract_products_portable(double* x, const int* rows, const double* a, int count,
                                const double* m);

#define ATNET_BLOCK_KERNELS(K)                                                                  \
  template <>                                                                                   \
  ATNET_CLONED void subtract_products_portable<K>(double* x, const int* rows, const double* a,  \
                                                  int count, const double* m) {                 \
    subtract_products_body<K>(x, rows, a, count, m);                                            \
  }
ATNET_BLOCK_KERNELS(2)
ATNET_BLOCK_KERNELS(3)
ATNET_BLOCK_KERNELS(4)
ATNET_BLOCK_KERNELS(6)
#undef ATNET_BLOCK_KERNELS

// f(std::integral_constant<int, R>()) for the update's rank R = r (1 ≤ r ≤ K).
template <int K, class F>
void with_rank(int r, F&& f) {
  switch (r) {
    case 1: return f(std::integral_constant<int, 1>());
    case 2: if constexpr (K >= 2) return f(std::integral_constant<int, 2>()); break;
    case 3: if constexpr (K >= 3) return f(std::integral_constant<int, 3>()); break;
    case 4: if constexpr (K >= 4) return f(std::integral_constant<int, 4>()); break;
    case 5: if constexpr (K >= 5) return f(std::integral_constant<int, 5>()); break;
    case 6: if constexpr (K >= 6) return f(std::integral_constant<int, 6>()); break;
    default: break;
  }
}

}  // namespace

template <int K>
void subtract_products(double* x, const int* rows, const double* a, int count, const double* m) {
#ifdef ATNET_HAVE_AVX2_BLOCKS
  if constexpr (K == 3) {
    if (avx2()) return subtract_products3_avx2(x, rows, a, count, m);
  }
  if constexpr (K == 6) {
    if (avx2()) return subtract_products6_avx2(x, rows, a, count, m);
  }
#endif
  subtract_products_portable<K>(x, rows, a, count, m);
}

template <int K>
void apply_reflections(double* l, double* w, const int* rows, int count, int r, const double* u0,
                       const double* V, const double* UT, const double* VT) {
  with_rank<K>(r, [&](auto rank) {
    constexpr int R = decltype(rank)::value;
#ifdef ATNET_HAVE_AVX2_BLOCKS
    if constexpr (K == 3) {
      if (avx2()) return apply_reflections3_avx2<R>(l, w, rows, count, u0, V, UT, VT);
    }
    if constexpr (K == 6) {
      if (avx2()) return apply_reflections6_avx2<R>(l, w, rows, count, u0, V, UT, VT);
    }
#endif
    apply_reflections_rank<K, R>(l, w, rows, count, u0, V, UT, VT);
  });
}

#define ATNET_BLOCK_KERNELS(K)                                                                  \
  template void subtract_products<K>(double*, const int*, const double*, int, const double*);    \
  template void apply_reflections<K>(double*, double*, const int*, int, int, const double*,      \
                                     const double*, const double*, const double*);
ATNET_BLOCK_KERNELS(2)
ATNET_BLOCK_KERNELS(3)
ATNET_BLOCK_KERNELS(6)
#undef ATNET_BLOCK_KERNELS
// The certificate matrix's 4 × 4 blocks (3-D) are factored, never updated.
template void subtract_products<4>(double*, const int*, const double*, int, const double*);

bool force_portable_block_kernels_for_testing(bool portable) {
#ifdef ATNET_HAVE_AVX2_BLOCKS
  g_portable.store(portable);
  return g_has_avx2;
#else
  (void)portable;
  return false;
#endif
}

}  // namespace atnet::graph::detail
