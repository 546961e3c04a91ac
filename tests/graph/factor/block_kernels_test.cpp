// The block kernels (libgraph/src/factor/block_kernels.hpp), each version — the AVX2 one where the
// processor has it and the portable one — against Eigen's dense products of the same blocks.
#include "factor/block_kernels.hpp"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <random>
#include <vector>

namespace atnet::graph {
namespace {

// Restores the kernels' own choice when a test ends, pass or fail.
struct PortableFor {
  explicit PortableFor(bool portable) { detail::force_portable_block_kernels_for_testing(portable); }
  ~PortableFor() { detail::force_portable_block_kernels_for_testing(false); }
};

Eigen::MatrixXd random_matrix(std::mt19937& rng, int rows, int cols) {
  std::normal_distribution<double> n;
  Eigen::MatrixXd M(rows, cols);
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) M(i, j) = n(rng);
  return M;
}

template <int K>
void subtract_products_equal_the_dense_products(bool portable) {
  const PortableFor seam(portable);
  std::mt19937 rng(5 + K);
  const int blocks = 9, count = 5;
  const std::vector<int> rows = {7, 0, 4, 8, 2};  // distinct targets, in no order
  std::vector<double> x(static_cast<std::size_t>(blocks) * K * K), a(count * K * K);
  for (auto& v : x) v = std::normal_distribution<double>()(rng);
  for (auto& v : a) v = std::normal_distribution<double>()(rng);
  const Eigen::MatrixXd M = random_matrix(rng, K, K);
  std::vector<double> expected = x;
  for (int t = 0; t < count; ++t) {
    Eigen::Map<Eigen::MatrixXd> X(&expected[static_cast<std::size_t>(rows[t]) * K * K], K, K);
    const Eigen::Map<const Eigen::MatrixXd> A(&a[static_cast<std::size_t>(t) * K * K], K, K);
    X -= A * M;
  }
  detail::subtract_products<K>(x.data(), rows.data(), a.data(), count, M.data());
  for (std::size_t q = 0; q < x.size(); ++q) EXPECT_NEAR(x[q], expected[q], 1e-12) << q;
}

// [L W] Q with Q = I − Y T Yᵀ, Y = [diag(u0); V]: the kernel's L −= P T diag(u0),
// W −= P T Vᵀ (P = L diag(u0) + W V) against the product with Q formed whole.
template <int K>
void reflections_equal_the_dense_product(int r, bool portable) {
  const PortableFor seam(portable);
  std::mt19937 rng(11 + K + 7 * r);
  const int blocks = 6, count = 4;
  const std::vector<int> rows = {5, 1, 3, 0};
  std::vector<double> l(count * K * K), w(static_cast<std::size_t>(blocks) * K * K);
  for (auto& v : l) v = std::normal_distribution<double>()(rng);
  for (auto& v : w) v = std::normal_distribution<double>()(rng);
  const Eigen::VectorXd u0 = random_matrix(rng, K, 1);
  const Eigen::MatrixXd V = random_matrix(rng, r, K);
  Eigen::MatrixXd T = random_matrix(rng, K, K).triangularView<Eigen::Upper>();
  Eigen::MatrixXd Y = Eigen::MatrixXd::Zero(K + r, K);
  Y.topRows(K) = u0.asDiagonal();
  Y.bottomRows(r) = V;
  const Eigen::MatrixXd Q = Eigen::MatrixXd::Identity(K + r, K + r) - Y * T * Y.transpose();
  std::vector<double> l_expected = l, w_expected = w;
  for (int t = 0; t < count; ++t) {
    Eigen::Map<Eigen::MatrixXd> L(&l_expected[static_cast<std::size_t>(t) * K * K], K, K);
    Eigen::Map<Eigen::MatrixXd> W(&w_expected[static_cast<std::size_t>(rows[t]) * K * K], K, K);
    Eigen::MatrixXd LW(K, K + r);
    LW << L, W.leftCols(r);
    const Eigen::MatrixXd out = LW * Q;
    L = out.leftCols(K);
    W.leftCols(r) = out.rightCols(r);
  }
  const Eigen::MatrixXd UT = T * u0.asDiagonal();
  const Eigen::MatrixXd VT = T * V.transpose();
  detail::apply_reflections<K>(l.data(), w.data(), rows.data(), count, r, u0.data(), V.data(),
                               UT.data(), VT.data());
  for (std::size_t q = 0; q < l.size(); ++q) EXPECT_NEAR(l[q], l_expected[q], 1e-11) << q;
  for (std::size_t q = 0; q < w.size(); ++q) EXPECT_NEAR(w[q], w_expected[q], 1e-11) << q;
}

// (Where the processor lacks AVX2 and FMA both runs take the portable versions.)
TEST(BlockKernels, SubtractProductsEqualTheDenseProducts) {
  for (bool portable : {false, true}) {
    subtract_products_equal_the_dense_products<2>(portable);
    subtract_products_equal_the_dense_products<3>(portable);
    subtract_products_equal_the_dense_products<6>(portable);
  }
}

TEST(BlockKernels, ReflectionsEqualTheDenseProduct) {
  for (bool portable : {false, true}) {
    for (int r = 1; r <= 2; ++r) reflections_equal_the_dense_product<2>(r, portable);
    for (int r = 1; r <= 3; ++r) reflections_equal_the_dense_product<3>(r, portable);
    for (int r = 1; r <= 6; ++r) reflections_equal_the_dense_product<6>(r, portable);
  }
}

}  // namespace
}  // namespace atnet::graph
