#include "atnet/ceres/ceres_backend.hpp"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <memory>

#include "atnet/graph/network/noise.hpp"

namespace atnet::ceres_backend {
namespace {

using graph::NoiseModel;

// e = (Z⁻¹ (Xi⁻¹ Xj)) as (x, y, θ), whitened.
struct Error2 {
  Error2(const Pose2& z, const Eigen::Matrix3d& sqrt_info) : z_(z), s_(sqrt_info) {}
  template <class T>
  bool operator()(const T* xi, const T* xj, T* r) const {
    using std::atan2, std::cos, std::sin;
    const T ci = cos(xi[2]), si = sin(xi[2]);
    const T dx = xj[0] - xi[0], dy = xj[1] - xi[1];
    const T lx = ci * dx + si * dy, ly = -si * dx + ci * dy;  // Xi⁻¹ Xj translation
    const T cz = T(z_.cos_theta()), sz = T(z_.sin_theta());
    const T ex = cz * (lx - T(z_.x)) + sz * (ly - T(z_.y));
    const T ey = -sz * (lx - T(z_.x)) + cz * (ly - T(z_.y));
    T et = xj[2] - xi[2] - T(z_.theta());
    et = atan2(sin(et), cos(et));
    const T e[3] = {ex, ey, et};
    for (int a = 0; a < 3; ++a) r[a] = T(s_(a, 0)) * e[0] + T(s_(a, 1)) * e[1] + T(s_(a, 2)) * e[2];
    return true;
  }
  Pose2 z_;
  Eigen::Matrix3d s_;
};

// e = [t; q_vec] of Z⁻¹ (Xi⁻¹ Xj) with w ≥ 0, whitened.
struct Error3 {
  Error3(const Pose3& z, const Eigen::Matrix<double, 6, 6>& sqrt_info) : z_(z), s_(sqrt_info) {}
  template <class T>
  bool operator()(const T* ti, const T* qi, const T* tj, const T* qj, T* r) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> pi(ti), pj(tj);
    const Eigen::Map<const Eigen::Quaternion<T>> Qi(qi), Qj(qj);
    const Eigen::Quaternion<T> qiinv = Qi.conjugate();
    const Eigen::Matrix<T, 3, 1> dt = qiinv * (pj - pi);
    const Eigen::Quaternion<T> dq = qiinv * Qj;
    const Eigen::Quaternion<T> zq = z_.q.conjugate().cast<T>();
    const Eigen::Matrix<T, 3, 1> et = zq * (dt - z_.t.cast<T>());
    Eigen::Quaternion<T> eq = zq * dq;
    if (eq.w() < T(0)) eq.coeffs() = -eq.coeffs();
    Eigen::Matrix<T, 6, 1> e;
    e << et, eq.vec();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> res(r);
    res = s_.cast<T>() * e;
    return true;
  }
  Pose3 z_;
  Eigen::Matrix<double, 6, 6> s_;
};

template <class Pose>
Expected<typename Pose::Covariance> information_of(const graph::Edge<Pose>& e) {
  if (e.file_noise && e.file_noise->model == NoiseModel::kG2oLocal)
    return e.file_noise->information;
  return graph::information_from_covariance(e.at.mean, e.at.cov, NoiseModel::kG2oLocal);
}

::ceres::LossFunction* loss_of(const graph::EstimateOptions& o) {
  // Ceres's losses take s = ‖r‖² and a scale in the same units as atnet's (δ², c²).
  const double a2 = o.loss_scale * o.loss_scale;
  switch (o.loss) {
    case graph::RobustLoss::kNone:
      return nullptr;
    case graph::RobustLoss::kHuber:
      return new ::ceres::HuberLoss(o.loss_scale);
    case graph::RobustLoss::kCauchy:
      return new ::ceres::CauchyLoss(std::sqrt(a2));
  }
  return nullptr;
}

}  // namespace

template <class Pose>
Expected<graph::Estimate<Pose>> estimate(const graph::Network<Pose>& net,
                                         const graph::EstimateOptions& o) {
  using graph::Estimate;
  if (net.frame_count() == 0 || net.at_count() == 0) return Error{"the network is empty"};
  Estimate<Pose> est;
  est.reference = o.reference.empty() ? graph::default_reference(net) : o.reference;
  auto init = graph::initial_values(net, est.reference, o.initialisation, &est.initialisation);
  if (!init) return init.error();
  est.poses = std::move(init).value();
  est.chi2_initial = graph::chi2(net, est.poses);

  ::ceres::Problem::Options po;
  po.loss_function_ownership = ::ceres::TAKE_OWNERSHIP;
  ::ceres::Problem problem(po);
  std::vector<std::array<double, 7>> blocks(net.frame_count());  // 2-D: x y θ; 3-D: t, q(xyzw)
  for (graph::FrameId f = 0; f < net.frame_count(); ++f) {
    const Pose& p = est.poses[f];
    if constexpr (Pose::kDof == 3) {
      blocks[f] = {p.x, p.y, p.theta(), 0, 0, 0, 0};
    } else {
      blocks[f] = {p.t.x(), p.t.y(), p.t.z(), p.q.x(), p.q.y(), p.q.z(), p.q.w()};
    }
  }
  for (graph::AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    auto info = information_of(e);
    if (!info) return Error{"AT '" + e.name + "': " + info.error().message};
    // Whitening: Ω = Lᵀ-free form S with SᵀS = Ω (S = Lᵀ for Ω = L Lᵀ).
    const typename Pose::Covariance S =
        Eigen::LLT<typename Pose::Covariance>(info.value()).matrixU();
    if constexpr (Pose::kDof == 3) {
      auto* cost = new ::ceres::AutoDiffCostFunction<Error2, 3, 3, 3>(new Error2(e.at.mean, S));
      problem.AddResidualBlock(cost, loss_of(o), blocks[e.from].data(), blocks[e.to].data());
    } else {
      auto* cost =
          new ::ceres::AutoDiffCostFunction<Error3, 6, 3, 4, 3, 4>(new Error3(e.at.mean, S));
      problem.AddResidualBlock(cost, loss_of(o), blocks[e.from].data(), blocks[e.from].data() + 3,
                               blocks[e.to].data(), blocks[e.to].data() + 3);
    }
  }
  if constexpr (Pose::kDof == 6) {
    for (auto& b : blocks) {
      if (problem.HasParameterBlock(b.data() + 3)) {
        problem.SetManifold(b.data() + 3, new ::ceres::EigenQuaternionManifold());
      }
    }
  }
  for (graph::FrameId f : est.reference) {
    if (!problem.HasParameterBlock(blocks[f].data())) continue;
    problem.SetParameterBlockConstant(blocks[f].data());
    if constexpr (Pose::kDof == 6) problem.SetParameterBlockConstant(blocks[f].data() + 3);
  }
  ::ceres::Solver::Options so;
  so.linear_solver_type = ::ceres::SPARSE_NORMAL_CHOLESKY;
  so.sparse_linear_algebra_library_type = ::ceres::SUITE_SPARSE;
  so.max_num_iterations = o.max_iterations;
  so.function_tolerance = o.relative_chi2_tolerance;
  so.gradient_tolerance = 1e-16;
  so.parameter_tolerance = o.step_tolerance;
  so.num_threads = 1;
  so.logging_type = ::ceres::SILENT;
  ::ceres::Solver::Summary summary;
  ::ceres::Solve(so, &problem, &summary);
  for (graph::FrameId f = 0; f < net.frame_count(); ++f) {
    const auto& b = blocks[f];
    if constexpr (Pose::kDof == 3) {
      est.poses[f] = Pose2(b[0], b[1], b[2]);
    } else {
      est.poses[f] =
          Pose3(Eigen::Vector3d(b[0], b[1], b[2]), Eigen::Quaterniond(b[6], b[3], b[4], b[5]));
    }
  }
  // χ² from Ceres' own cost (½ Σ ‖r‖²), so a cross-check does not compare atnet with itself;
  // with a robust loss Ceres' cost is the robust one, and the plain χ² is evaluated.
  if (o.loss == graph::RobustLoss::kNone) {
    est.chi2_initial = 2.0 * summary.initial_cost;
    est.chi2_final = 2.0 * summary.final_cost;
  } else {
    est.chi2_final = graph::chi2(net, est.poses);
  }
  est.iterations = static_cast<int>(summary.iterations.size()) - 1;
  est.message = summary.message;
  if (summary.termination_type != ::ceres::CONVERGENCE &&
      summary.termination_type != ::ceres::NO_CONVERGENCE) {
    return Error{"Ceres failed: " + summary.message};
  }
  if (!std::isfinite(est.chi2_final)) return Error{"Ceres: the final χ² is not finite"};
  est.reason = summary.termination_type == ::ceres::CONVERGENCE ? graph::StopReason::kConverged
                                                               : graph::StopReason::kIterationLimit;
  return est;
}

template Expected<graph::Estimate<Pose2>> estimate(const graph::Network<Pose2>&,
                                                   const graph::EstimateOptions&);
template Expected<graph::Estimate<Pose3>> estimate(const graph::Network<Pose3>&,
                                                   const graph::EstimateOptions&);

}  // namespace atnet::ceres_backend
