// Internal to libgraph: how each AT enters the least-squares problem — its weight (the
// information over g2o's local error, or its translation's alone where the rotation is exactly
// known), the robust losses' weights and costs, and the check that exactly known rotations close
// their loops.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <string>
#include <vector>

#include "atnet/covariance.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/graph/network/residual.hpp"
#include "atnet/graph/options.hpp"

namespace atnet::graph::detail {

constexpr bool is2d(int dof) { return dof == 3; }

template <class Pose>
struct Weights {
  std::vector<typename Pose::Covariance> information;  // g2o local error; empty if singular
  std::vector<char> regular;                           // information exists
  bool rotations_exact = true;                         // every AT has an exactly known rotation
};

// The weight of one AT: the information over g2o's local error (the file's own, or converted
// from the covariance), whether it exists, and whether the AT's rotation is exactly known.
template <class Pose>
struct EdgeWeight {
  typename Pose::Covariance information = Pose::Covariance::Zero();
  bool regular = false;
  bool rotation_exact = false;
};

template <class Pose>
EdgeWeight<Pose> edge_weight(const Edge<Pose>& e) {
  constexpr int kT = is2d(Pose::kDof) ? 2 : 3, kR = Pose::kDof - kT;
  EdgeWeight<Pose> w;
  if (e.file_noise && e.file_noise->model == NoiseModel::kG2oLocal) {
    w.information = e.file_noise->information;
    w.regular = true;
    return w;
  }
  auto info = information_from_covariance(e.at.mean, e.at.cov, NoiseModel::kG2oLocal);
  if (info) {
    w.information = info.value();
    w.regular = true;
  }
  w.rotation_exact = e.at.cov.template bottomRightCorner<kR, kR>().isZero(0.0) &&
                     e.at.cov.template topRightCorner<kT, kR>().isZero(0.0);
  return w;
}

template <class Pose>
std::string singular_covariance_message(const Network<Pose>& net, const Edge<Pose>& e) {
  const auto ev = e.at.cov.diagonal();
  return "AT '" + e.name + "' (" + net.frame(e.from).name + " -> " + net.frame(e.to).name +
         ") has a singular or near-singular covariance (variances from " +
         std::to_string(ev.minCoeff()) + " to " + std::to_string(ev.maxCoeff()) +
         "): the global estimator needs well-conditioned positive-definite covariances, except "
         "in networks without angular error. The reducer handles exact components.";
}

// An AT without angular error is weighted by its translation information: the translation
// covariance must then be positive definite (an exactly known translation has no finite weight;
// the reducer handles it).
template <class Pose>
Status translation_weighable(const Edge<Pose>& e, const std::string& from, const std::string& to) {
  constexpr int kT = is2d(Pose::kDof) ? 2 : 3;
  const Eigen::Matrix<double, kT, kT> C = e.at.cov.template topLeftCorner<kT, kT>();
  Eigen::LLT<Eigen::Matrix<double, kT, kT>> llt(C);
  const double scale = C.diagonal().maxCoeff();
  if (llt.info() == Eigen::Success && scale > 0 &&
      llt.matrixLLT().diagonal().cwiseAbs2().minCoeff() > 1e-14 * scale)
    return {};
  return Error{"AT '" + e.name + "' (" + from + " -> " + to + ") has an exactly known (or singular) translation covariance: the estimators "
               "weight every AT by its information, which would be infinite. The reducer "
               "handles exact ATs (atnet reduce, or the reduce query method)."};
}

template <class Pose>
Expected<Weights<Pose>> weights_of(const Network<Pose>& net) {
  Weights<Pose> w;
  w.information.resize(net.at_count());
  w.regular.assign(net.at_count(), 0);
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const EdgeWeight<Pose> ew = edge_weight(e);
    w.information[k] = ew.information;
    w.regular[k] = ew.regular;
    if (!ew.rotation_exact) {
      w.rotations_exact = false;
      if (!ew.regular) return Error{singular_covariance_message(net, e)};
    } else if (Status s = translation_weighable(e, net.frame(e.from).name, net.frame(e.to).name);
               !s) {
      return Error{s.message()};
    }
  }
  return w;
}

inline double robust_weight(RobustLoss loss, double scale, double s) {
  switch (loss) {
    case RobustLoss::kNone:
      return 1.0;
    case RobustLoss::kHuber:
      return s <= scale * scale ? 1.0 : scale / std::sqrt(s);
    case RobustLoss::kCauchy:
      return 1.0 / (1.0 + s / (scale * scale));
  }
  return 1.0;
}

inline double robust_cost(RobustLoss loss, double scale, double s) {
  switch (loss) {
    case RobustLoss::kNone:
      return s;
    case RobustLoss::kHuber:
      return s <= scale * scale ? s : 2.0 * scale * std::sqrt(s) - scale * scale;
    case RobustLoss::kCauchy:
      return scale * scale * std::log1p(s / (scale * scale));
  }
  return s;
}

// An AT z between poses xi and xj where every rotation is exactly known closes its loop only if
// the rotations agree (to 1e-9 rad); `what` names the AT in the message.
template <class Pose>
Status check_exact_rotation_loop(const std::string& what, const Pose& xi, const Pose& xj,
                                 const Pose& z) {
  constexpr int kR = Pose::kDof == 3 ? 1 : 3;
  const double gap = minus(between(xi, xj), z).template tail<kR>().norm();
  if (gap > 1e-9) {
    return Error{what + " closes a loop of exactly known rotations with a rotation error of " +
                 std::to_string(gap) + " rad"};
  }
  return {};
}

}  // namespace atnet::graph::detail
