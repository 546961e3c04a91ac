// The peer of bench/outlier_bench: GTSAM's graduated non-convexity on a g2o log, built outside
// the project against a GTSAM build (bench/peers/README.md). Not part of atnet's build.
//
// usage: gtsam_gnc IN.g2o OUT.g2o [--3d]
// Solves IN with GncOptimizer<GncParams<LevenbergMarquardtParams>> and the truncated
// least-squares loss at GTSAM's default inlier threshold (the 0.99 χ² quantile of each factor's
// dimension), the odometry (ATs between consecutive ids) and a prior on the first pose as known
// inliers, from the odometry start; prints "rejected K" for every edge K (0-based, in the file's
// order) whose final weight is below 0.5, then "gnc_seconds S"; writes the solution to OUT.
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>

#include <gtsam/geometry/Pose2.h>
#include <gtsam/geometry/Pose3.h>
#include <gtsam/nonlinear/GncOptimizer.h>
#include <gtsam/nonlinear/LevenbergMarquardtOptimizer.h>
#include <gtsam/slam/BetweenFactor.h>
#include <gtsam/slam/PriorFactor.h>
#include <gtsam/slam/dataset.h>

#include "g2o_dimension.hpp"

template <class Pose>
int solve(const std::string& in, const std::string& out, bool is3d) {
  using namespace gtsam;
  auto [graph, file_values] = readG2o(in, is3d);
  const size_t edges = graph->size();
  // The odometry start: compose the consecutive-id ATs outward from the first pose.
  std::map<Key, Pose> odometry;
  std::map<Key, std::pair<Key, Pose>> next;  // key -> (key + 1, relation)
  GncParams<LevenbergMarquardtParams>::IndexVector known;
  for (size_t k = 0; k < edges; ++k) {
    auto f = std::dynamic_pointer_cast<BetweenFactor<Pose>>(graph->at(k));
    if (!f) continue;
    const Key a = f->key1(), b = f->key2();
    if (b == a + 1) {
      known.push_back(k);
      next.emplace(a, std::make_pair(b, f->measured()));
    } else if (a == b + 1) {
      known.push_back(k);
      next.emplace(b, std::make_pair(a, f->measured().inverse()));
    }
  }
  Values initial;
  Key first = file_values->keys().front();
  for (Key key : file_values->keys()) first = std::min(first, key);
  Pose p = file_values->at<Pose>(first);
  initial.insert(first, p);
  for (Key k = first;;) {
    auto it = next.find(k);
    if (it == next.end()) break;
    p = p.compose(it->second.second);
    k = it->second.first;
    if (initial.exists(k)) break;
    initial.insert(k, p);
  }
  for (Key key : file_values->keys())  // frames the odometry does not reach: the file's pose
    if (!initial.exists(key)) initial.insert(key, file_values->at<Pose>(key));
  const size_t dim = Pose::dimension;
  graph->add(PriorFactor<Pose>(first, initial.at<Pose>(first),
                               noiseModel::Isotropic::Sigma(dim, 1e-6)));
  known.push_back(graph->size() - 1);
  GncParams<LevenbergMarquardtParams> params;
  params.setLossType(GncLossType::TLS);
  params.setKnownInliers(known);
  const auto t0 = std::chrono::steady_clock::now();
  GncOptimizer<GncParams<LevenbergMarquardtParams>> gnc(*graph, initial, params);
  Values result = gnc.optimize();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const Vector& w = gnc.getWeights();
  for (size_t k = 0; k < edges; ++k)
    if (w(k) < 0.5) std::printf("rejected %zu\n", k);
  std::printf("gnc_seconds %.6f\n", s);
  NonlinearFactorGraph original;
  for (size_t k = 0; k < edges; ++k) original.add(graph->at(k));
  writeG2o(original, result, out);
  return 0;
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: gtsam_gnc IN.g2o OUT.g2o [--3d]\n");
    return 2;
  }
  bool is3d = argc > 3 && std::strcmp(argv[3], "--3d") == 0;
  is3d = is3d || is_3d_g2o(argv[1]);
  return is3d ? solve<gtsam::Pose3>(argv[1], argv[2], true)
              : solve<gtsam::Pose2>(argv[1], argv[2], false);
}
