// Internal to libgraph: the translations given fixed rotations — the linear model of a network
// without angular error, and its normal equations.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "atnet/graph/network/network.hpp"
#include "batch/frame_index.hpp"
#include "batch/normal_equations.hpp"
#include "batch/weights.hpp"

namespace atnet::graph::detail {

// Translations given fixed rotations: the translation part of g2o's error,
// e_t = R_zᵀ (R_iᵀ (t_j − t_i) − t_z) = A (t_j − t_i) − b with A = R_zᵀ R_iᵀ and b = R_zᵀ t_z,
// is linear in the translations (the model of a network without angular error).
template <class Pose>
struct TranslationModel {
  static constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  Eigen::Matrix<double, kT, kT> A;
  Eigen::Matrix<double, kT, 1> b;
};
template <class Pose>
TranslationModel<Pose> translation_model(const Pose& z, const Pose& xi) {
  using M = Eigen::Matrix<double, TranslationModel<Pose>::kT, TranslationModel<Pose>::kT>;
  const M RzT = M(z.rotation()).transpose();
  return {RzT * M(xi.rotation()).transpose(), RzT * z.translation()};
}
template <class Pose>
using TranslationInformation =
    std::vector<Eigen::Matrix<double, Pose::kDof == 3 ? 2 : 3, Pose::kDof == 3 ? 2 : 3>>;

// The normal equations of the translations given the poses' rotations.
template <class Pose, class System>
void build_translation_system(const Network<Pose>& net, const Index& ix,
                              const TranslationInformation<Pose>& info_t,
                              const std::vector<Pose>& poses, System& sys) {
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    const auto m = translation_model(e.at.mean, poses[e.from]);
    const int i = ix.block[e.from], j = ix.block[e.to];
    // Residual ρ = A t_j − A t_i − b, with the fixed frames' terms moved into r.
    auto r = m.b;
    if (i < 0) r += m.A * poses[e.from].translation();
    if (j < 0) r -= m.A * poses[e.to].translation();
    sys.add(i, j, -m.A, m.A, r, info_t[k]);
  }
}

// `pattern`: the analysed block pattern of the network's free frames (analysed here if null).
template <class Pose>
Status solve_translations(const Network<Pose>& net, const Index& ix,
                          const TranslationInformation<Pose>& info_t, std::vector<Pose>& poses,
                          PatternPtr pattern = nullptr) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  using Vec = Eigen::Matrix<double, kT, 1>;
  if (!pattern) pattern = BlockPattern::analyse(ix.free, block_pairs(net, ix));
  LinearSystem<kT> sys(ix.free, pattern);
  build_translation_system(net, ix, info_t, poses, sys);
  auto x = sys.solve();
  if (!x) return Error{"translation solve: " + x.error().message};
  for (FrameId f = 0; f < net.frame_count(); ++f) {
    const int b = ix.block[f];
    if (b < 0) continue;
    const Vec t = x.value().col(0).template segment<kT>(kT * b);
    if constexpr (kT == 2) {
      poses[f] = Pose2(t.x(), t.y(), poses[f].theta());
    } else {
      poses[f] = Pose3(t, poses[f].q);
    }
  }
  return {};
}

// The information of an AT's translation given its (exact) rotation, over the local error.
template <class Pose>
Eigen::Matrix<double, Pose::kDof == 3 ? 2 : 3, Pose::kDof == 3 ? 2 : 3> translation_information_of(
    const Edge<Pose>& e, const EdgeWeight<Pose>& w) {
  constexpr int kT = Pose::kDof == 3 ? 2 : 3;
  if (w.regular) return w.information.template topLeftCorner<kT, kT>();  // given the rotations
  // Exact rotation: the local translation covariance R_zᵀ C_tt R_z, inverted.
  const Eigen::Matrix<double, kT, kT> R = e.at.mean.rotation();
  const Eigen::Matrix<double, kT, kT> local =
      R.transpose() * e.at.cov.template topLeftCorner<kT, kT>() * R;
  return local.inverse();
}

template <class Pose>
TranslationInformation<Pose> translation_information(const Network<Pose>& net,
                                                     const Weights<Pose>& w) {
  TranslationInformation<Pose> out(net.at_count());
  for (AtId k = 0; k < net.at_count(); ++k) {
    EdgeWeight<Pose> ew;
    ew.information = w.information[k];
    ew.regular = w.regular[k];
    out[k] = translation_information_of(net.at(k), ew);
  }
  return out;
}

}  // namespace atnet::graph::detail
