// The start of the batch solve (estimate.hpp's Initialisation): the spanning tree of the most
// certain ATs, the chordal relaxation of the rotations with the translations solved given them,
// the file's poses, and the auto choice between them; the check that every frame is joined to a
// reference.
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <optional>
#include <queue>

#include "atnet/graph/batch/certify.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "batch/problem.hpp"
#include "batch/start.hpp"

namespace atnet::graph {

using detail::block_pairs;
using detail::Index;
using detail::index_frames;
using detail::LinearSystem;
using detail::solve_translations;
using detail::translation_information;
using detail::Weights;
using detail::weights_of;

namespace detail {

template <class Pose>
Status check_connected(const Network<Pose>& net, const std::vector<FrameId>& ref) {
  const auto c = net.components();
  std::vector<char> anchored(c.count, 0);
  for (FrameId f : ref) anchored[c.of_frame[f]] = 1;
  std::vector<std::string> lost;
  int count = 0;
  for (FrameId f = 0; f < net.frame_count(); ++f) {
    if (anchored[c.of_frame[f]]) continue;
    if (++count <= 10) lost.push_back(net.frame(f).name);
  }
  if (count == 0) return {};
  return Error{detail::not_connected_message(count, "frame(s) are", net.frame(ref.front()).name,
                                             lost)};
}

// Prim's algorithm outward from the reference frames over the most certain ATs (smallest
// covariance trace first); poses by compounding. Frames already placed keep their pose.
template <class Pose>
void grow_tree(const Network<Pose>& net, const std::vector<FrameId>& ref,
               std::vector<std::optional<Pose>>& pose) {
  const auto inc = net.incidence();
  using Item = std::pair<double, std::pair<AtId, FrameId>>;  // (cost, (AT, frame it reaches))
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  std::vector<char> done(net.frame_count(), 0);
  auto cost = [&](AtId e) { return net.at(e).at.cov.trace(); };
  auto visit = [&](FrameId f) {
    done[f] = 1;
    for (AtId e : inc[f]) {
      const FrameId o = net.at(e).from == f ? net.at(e).to : net.at(e).from;
      if (!done[o]) queue.push({cost(e), {e, o}});
    }
  };
  for (FrameId f : ref) {
    if (!pose[f]) pose[f] = Pose();
    visit(f);
  }
  while (!queue.empty()) {
    const auto [c, item] = queue.top();
    queue.pop();
    const auto [e, f] = item;
    if (done[f]) continue;
    const auto& a = net.at(e);
    const bool forward = a.to == f;
    const FrameId from = forward ? a.from : a.to;
    if (!pose[f])
      pose[f] =
          forward ? compose(*pose[from], a.at.mean) : compose(*pose[from], inverse(a.at.mean));
    visit(f);
  }
}

template <class Pose>
Status chordal_rotations(const Network<Pose>& net, const Index& ix, const Weights<Pose>& w,
                         std::vector<Pose>& poses, const detail::PatternPtr& pattern) {
  if constexpr (Pose::kDof == 3) {
    using M = Eigen::Matrix2d;
    LinearSystem<2> sys(ix.free, pattern);
    for (AtId k = 0; k < net.at_count(); ++k) {
      const auto& e = net.at(k);
      const M Mz = e.at.mean.rotation();  // v_j = M_z v_i for v = (cos, sin)
      const double wt =
          w.regular[k] ? w.information[k](2, 2) : 1.0 / std::max(e.at.cov(2, 2), 1e-12);
      const int i = ix.block[e.from], j = ix.block[e.to];
      Eigen::Vector2d r = Eigen::Vector2d::Zero();
      const Eigen::Vector2d vi(poses[e.from].cos_theta(), poses[e.from].sin_theta());
      const Eigen::Vector2d vj(poses[e.to].cos_theta(), poses[e.to].sin_theta());
      if (i < 0) r += Mz * vi;
      if (j < 0) r -= vj;
      sys.add(i, j, -Mz, M::Identity(), r, wt * M::Identity());
    }
    auto x = sys.solve();
    if (!x) return Error{"chordal rotations: " + x.error().message};
    for (FrameId f = 0; f < net.frame_count(); ++f) {
      const int b = ix.block[f];
      if (b < 0) continue;
      const Eigen::Vector2d v = x.value().col(0).segment<2>(2 * b);
      poses[f] = Pose2(poses[f].x, poses[f].y, std::atan2(v.y(), v.x()));
    }
  } else {
    // R_j = R_i R_z row by row: each row u = R(r, :)ᵀ obeys u_j = R_zᵀ u_i, so the three rows are
    // three right-hand sides of one system of 3 unknowns per frame (the weights are isotropic).
    using M = Eigen::Matrix3d;
    LinearSystem<3, 3> sys(ix.free, pattern);
    for (AtId k = 0; k < net.at_count(); ++k) {
      const auto& e = net.at(k);
      const M RzT = e.at.mean.rotation().transpose();
      double wt;
      if (w.regular[k]) {
        wt = w.information[k].template bottomRightCorner<3, 3>().trace() / 12.0;  // q_vec ≈ φ/2
      } else {
        wt = 3.0 / std::max(e.at.cov.template bottomRightCorner<3, 3>().trace(), 1e-12);
      }
      const int i = ix.block[e.from], j = ix.block[e.to];
      // Column r of the right-hand side is row r of the fixed frames' rotations, moved across.
      M r = M::Zero();
      if (i < 0) r += RzT * poses[e.from].rotation().transpose();
      if (j < 0) r -= poses[e.to].rotation().transpose();
      sys.add(i, j, -RzT, M::Identity(), r, wt * M::Identity());
    }
    auto x = sys.solve();
    if (!x) return Error{"chordal rotations: " + x.error().message};
    for (FrameId f = 0; f < net.frame_count(); ++f) {
      const int b = ix.block[f];
      if (b < 0) continue;
      const M R = x.value().middleRows<3>(3 * b).transpose();  // column r back to row r
      Eigen::JacobiSVD<M> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
      M D = M::Identity();
      D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
      const M P = svd.matrixU() * D * svd.matrixV().transpose();
      poses[f] = Pose3(poses[f].t, Eigen::Quaterniond(P));
    }
  }
  return {};
}

template Status check_connected(const Network<Pose2>&, const std::vector<FrameId>&);
template Status check_connected(const Network<Pose3>&, const std::vector<FrameId>&);
template Status chordal_rotations(const Network<Pose2>&, const Index&, const Weights<Pose2>&,
                                  std::vector<Pose2>&, const PatternPtr&);
template Status chordal_rotations(const Network<Pose3>&, const Index&, const Weights<Pose3>&,
                                  std::vector<Pose3>&, const PatternPtr&);

// initial_values on the free frames' index `ix` (of `ref`) and its analysed block pattern (the
// estimator shares both with its normal equations).
template <class Pose>
Expected<std::vector<Pose>> start_values(const Network<Pose>& net,
                                         const std::vector<FrameId>& ref, Initialisation how,
                                         Initialisation* used, const Weights<Pose>& w,
                                         const Index& ix, const detail::PatternPtr& pattern) {
  const bool file_poses = std::any_of(net.frames().begin(), net.frames().end(),
                                      [](const auto& f) { return f.initial.has_value(); });
  auto start = [&](Initialisation which) -> Expected<std::vector<Pose>> {
    std::vector<std::optional<Pose>> pose(net.frame_count());
    for (FrameId f : ref) pose[f] = net.frame(f).initial.value_or(Pose());
    if (which == Initialisation::kFile) {
      for (FrameId f = 0; f < net.frame_count(); ++f)
        if (net.frame(f).initial) pose[f] = net.frame(f).initial;
    }
    // The chordal relaxation reads only the reference frames' poses and sets every other one
    // whole; the file's start needs the tree only for frames the file gives no pose.
    const bool placed = std::all_of(pose.begin(), pose.end(), [](const auto& p) { return p; });
    if (which != Initialisation::kChordal && !placed) grow_tree(net, ref, pose);
    std::vector<Pose> out(net.frame_count());
    for (FrameId f = 0; f < net.frame_count(); ++f) out[f] = pose[f].value_or(Pose());
    if (which == Initialisation::kChordal) {
      if (Status s = chordal_rotations(net, ix, w, out, pattern); !s) return Error{s.message()};
      if (Status s = solve_translations(net, ix, translation_information(net, w), out, pattern);
          !s) {
        return Error{s.message()};
      }
    }
    return out;
  };
  if (how == Initialisation::kCertified) {
    if (used) *used = how;
    auto chordal = start(Initialisation::kChordal);
    if (!chordal) return chordal;
    auto c = certified_optimum(net, chordal.value(), ref.front());
    if (!c) return Error{"init certified: " + c.error().message};
    std::vector<Pose> out = std::move(c->isotropic_poses);
    for (FrameId f : ref) out[f] = chordal.value()[f];  // the gauge's frames keep their poses
    return out;
  }
  if (how != Initialisation::kAuto) {
    if (used) *used = how;
    return start(how);
  }
  auto chordal = start(Initialisation::kChordal);
  if (used) *used = Initialisation::kChordal;
  if (!file_poses) return chordal;
  auto file = start(Initialisation::kFile);
  if (!file) return file;
  if (chordal && !(chi2(net, file.value()) < chi2(net, chordal.value()))) return chordal;
  if (used) *used = Initialisation::kFile;
  return file;
}

}  // namespace detail

template <class Pose>
Expected<std::vector<Pose>> initial_values(const Network<Pose>& net,
                                           const std::vector<FrameId>& ref, Initialisation how,
                                           Initialisation* used) {
  for (FrameId f : ref) {
    if (f < 0 || f >= net.frame_count()) return Error{"reference frame id out of range"};
  }
  auto w = weights_of(net);
  if (!w) return w.error();
  const Index ix = index_frames(net.frame_count(), ref);
  return detail::start_values(net, ref, how, used, w.value(), ix,
                      BlockPattern::analyse(ix.free, block_pairs(net, ix)));
}


#define AT_INSTANTIATE(Pose)                                                                     \
  template void detail::grow_tree(const Network<Pose>&, const std::vector<FrameId>&,            \
                                  std::vector<std::optional<Pose>>&);                           \
  template Expected<std::vector<Pose>> detail::start_values(                                     \
      const Network<Pose>&, const std::vector<FrameId>&, Initialisation, Initialisation*,        \
      const Weights<Pose>&, const Index&, const detail::PatternPtr&);                            \
  template Expected<std::vector<Pose>> initial_values(const Network<Pose>&,                      \
                                                      const std::vector<FrameId>&,               \
                                                      Initialisation, Initialisation*);

AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
