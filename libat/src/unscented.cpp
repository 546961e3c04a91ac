#include "atnet/unscented.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <vector>

namespace atnet {

template <class Pose>
ApproxTransform<Pose> unscented(std::span<const ApproxTransform<Pose>> inputs,
                                const std::function<Pose(std::span<const Pose>)>& f,
                                const UnscentedOptions& o) {
  constexpr int d = Pose::kDof;
  using Vec = typename Pose::Tangent;
  using Mat = typename Pose::Covariance;
  const int n = d * static_cast<int>(inputs.size());
  std::vector<Pose> x(inputs.size());
  for (std::size_t i = 0; i < inputs.size(); ++i) x[i] = inputs[i].mean;
  const Pose centre = f(x);
  if (n == 0) return {centre, Mat::Zero()};
  const double lambda = o.alpha * o.alpha * (n + o.kappa) - n;
  const double wm0 = lambda / (n + lambda), wc0 = wm0 + (1.0 - o.alpha * o.alpha + o.beta);
  const double wi = 0.5 / (n + lambda);
  const double spread = std::sqrt(n + lambda);
  std::vector<Pose> points;
  points.reserve(2 * n);
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    Eigen::SelfAdjointEigenSolver<Mat> es(Mat(0.5 * (inputs[i].cov + inputs[i].cov.transpose())));
    const Mat root = es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
    for (int c = 0; c < d; ++c) {
      for (double sign : {1.0, -1.0}) {
        x[i] = plus(inputs[i].mean, Vec(sign * spread * root.col(c)));
        points.push_back(f(x));
      }
    }
    x[i] = inputs[i].mean;
  }
  // The weighted mean on the manifold, from the central point.
  Pose mean = centre;
  for (int it = 0; it < 5; ++it) {
    Vec step = wm0 * minus(centre, mean);
    for (const Pose& p : points) step += wi * minus(p, mean);
    mean = plus(mean, step);
    if (step.norm() < 1e-15) break;
  }
  Mat cov = wc0 * minus(centre, mean) * minus(centre, mean).transpose();
  for (const Pose& p : points) {
    const Vec v = minus(p, mean);
    cov += wi * v * v.transpose();
  }
  return {mean, 0.5 * (cov + cov.transpose())};
}

template <class Pose>
ApproxTransform<Pose> unscented_compound_chain(std::span<const ApproxTransform<Pose>> chain,
                                               const UnscentedOptions& o,
                                               const std::vector<bool>& reversed) {
  return unscented<Pose>(
      chain,
      [&](std::span<const Pose> p) {
        Pose r;
        for (std::size_t k = 0; k < p.size(); ++k) {
          r = compose(r, k < reversed.size() && reversed[k] ? inverse(p[k]) : p[k]);
        }
        return r;
      },
      o);
}

#define ATNET_INSTANTIATE(Pose)                                                          \
  template ApproxTransform<Pose> unscented(std::span<const ApproxTransform<Pose>>,       \
                                           const std::function<Pose(std::span<const Pose>)>&, \
                                           const UnscentedOptions&);                     \
  template ApproxTransform<Pose> unscented_compound_chain(                               \
      std::span<const ApproxTransform<Pose>>, const UnscentedOptions&, const std::vector<bool>&);
ATNET_INSTANTIATE(Pose2)
ATNET_INSTANTIATE(Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet
