// The peer of bench/recursive_bench: GTSAM's iSAM2 on a g2o log, frame by frame as a robot meets
// it, built outside the project against a GTSAM build (bench/peers/README.md). Not part of
// atnet's build.
//
// usage: gtsam_isam2 IN.g2o OUT [--3d] [--threshold T] [--skip N] [--order file|frame]
// The log's edges in file order (or, with --order frame, each edge where its later frame comes:
// a loop closure when the robot reaches its newer end; frames numbered along the trajectory), one
// iSAM2 update each (a new frame starts where the map puts
// the known one, moved by the edge), as atnet's recursive_bench adds one AT a step; after every
// update the marginal covariance of the newest frame is asked (the robot's question). An edge
// between two frames not yet known waits until one of them is. Re-linearisation: threshold T
// (default 0.1) every N updates (default 10), GTSAM's other parameters at their defaults. A prior
// on the first frame fixes the gauge. Prints "updates K", "isam2_seconds S" (all updates and
// queries), "step_median_ms", "step_p99_ms", "step_max_ms" (one step: an edge's update and its
// query), "waiting W" (edges never reached), "relinearized R" (variables over the run) and
// "gtsam_error E" (GTSAM's own 2 × error at the last step, a cross-check of the bench's χ²),
// and writes the estimate after the last update to OUT, a pose per line to full precision: "ID x
// y theta" or "ID x y z qx qy qz qw"; then one more update that re-linearises every variable past
// the threshold, and that estimate to OUT.settled.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include <gtsam/geometry/Pose2.h>
#include <gtsam/geometry/Pose3.h>
#include <gtsam/nonlinear/ISAM2.h>
#include <gtsam/slam/BetweenFactor.h>
#include <gtsam/slam/PriorFactor.h>
#include <gtsam/slam/dataset.h>

#include "g2o_dimension.hpp"

namespace {

using Clock = std::chrono::steady_clock;

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5));
  return v[k];
}

template <class Pose>
bool write_poses(const gtsam::Values& result, const std::string& out);

template <class Pose>
int run(const std::string& in, const std::string& out, bool is3d, double threshold, int skip,
        bool frame_order) {
  using namespace gtsam;
  auto [graph, file_values] = readG2o(in, is3d);
  ISAM2Params params;
  params.relinearizeThreshold = threshold;
  params.relinearizeSkip = skip;
  ISAM2 isam(params);
  std::set<Key> known;
  NonlinearFactorGraph pending_factors;
  Values pending_values;
  std::vector<double> steps;
  Key newest = 0;
  bool any = false;
  double sink = 0.0;
  double total = 0.0, carried = 0.0;
  std::size_t relinearized = 0;
  auto update = [&] {
    if (pending_factors.empty() && pending_values.empty()) return;
    const auto t0 = Clock::now();
    const ISAM2Result res = isam.update(pending_factors, pending_values);
    relinearized += res.variablesRelinearized;
    const Matrix cov = isam.marginalCovariance(newest);
    const double s = carried + std::chrono::duration<double>(Clock::now() - t0).count();
    carried = 0.0;
    sink += cov(0, 0);
    steps.push_back(s);
    total += s;
    pending_factors = NonlinearFactorGraph();
    pending_values.clear();
  };
  std::deque<std::size_t> waiting;  // edges between two frames not yet known
  auto place = [&](std::size_t k) -> bool {  // false: both frames unknown (wait)
    auto f = std::dynamic_pointer_cast<BetweenFactor<Pose>>(graph->at(k));
    if (!f) return true;
    const Key a = f->key1(), b = f->key2();
    const bool ka = known.count(a) > 0, kb = known.count(b) > 0;
    if (!ka && !kb) return false;
    if (!ka || !kb) {
      // The new frame starts where the map now puts the known one, moved by the edge (as a
      // robot would start it); the time counts towards the new frame's step.
      const auto t0 = Clock::now();
      const Key fresh = ka ? b : a;
      const Key old_key = ka ? a : b;
      const Pose from = pending_values.exists(old_key) ? pending_values.at<Pose>(old_key)
                                                      : isam.calculateEstimate<Pose>(old_key);
      const Pose start = ka ? from.compose(f->measured()) : from.compose(f->measured().inverse());
      pending_values.insert(fresh, start);
      known.insert(fresh);
      newest = fresh;
      carried = std::chrono::duration<double>(Clock::now() - t0).count();
    }
    pending_factors.add(f);
    update();  // one step per AT, as the log brings them
    return true;
  };
  // The gauge: the first frame of the log at its file pose.
  Key first = file_values->keys().front();
  for (std::size_t k = 0; k < graph->size(); ++k) {
    auto f = std::dynamic_pointer_cast<BetweenFactor<Pose>>(graph->at(k));
    if (f) {
      first = f->key1();
      break;
    }
  }
  const Pose p0 = file_values->exists(first) ? file_values->at<Pose>(first) : Pose();
  pending_values.insert(first, p0);
  known.insert(first);
  newest = first;
  pending_factors.add(PriorFactor<Pose>(first, p0, noiseModel::Isotropic::Sigma(Pose::dimension, 1e-6)));
  std::vector<std::size_t> order(graph->size());
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
  if (frame_order) {
    auto later = [&](std::size_t k) -> Key {
      const auto& f = graph->at(k);
      Key m = 0;
      for (Key key : f->keys()) m = std::max(m, key);
      return m;
    };
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return later(a) < later(b); });
  }
  for (std::size_t k : order) {
    if (!place(k)) {
      waiting.push_back(k);
      continue;
    }
    any = true;
    for (bool moved = true; moved && !waiting.empty();) {  // released by a new frame
      moved = false;
      for (std::size_t w = 0; w < waiting.size(); ++w) {
        if (place(waiting[w])) {
          waiting.erase(waiting.begin() + static_cast<std::ptrdiff_t>(w));
          moved = true;
          break;
        }
      }
    }
  }
  update();
  if (!any) {
    std::fprintf(stderr, "gtsam_isam2: no edges in %s\n", in.c_str());
    return 1;
  }
  const Values result = isam.calculateEstimate();
  std::printf("updates %zu\n", steps.size());
  std::printf("isam2_seconds %.6f\n", total);
  std::printf("step_median_ms %.6f\n", 1e3 * percentile(steps, 0.5));
  std::printf("step_p99_ms %.6f\n", 1e3 * percentile(steps, 0.99));
  std::printf("step_max_ms %.6f\n", 1e3 * *std::max_element(steps.begin(), steps.end()));
  std::printf("waiting %zu\n", waiting.size());
  std::printf("relinearized %zu\n", relinearized);
  std::printf("gtsam_error %.9g\n", 2.0 * graph->error(result));  // (GTSAM's own χ²)
  if (sink < 0) std::printf("(unreachable)\n");
  // After the log: one more update that re-linearises every variable past the threshold (the
  // estimate once iSAM2 has settled on the last ATs), written to OUT.settled.
  ISAM2UpdateParams force;
  force.force_relinearize = true;
  isam.update(NonlinearFactorGraph(), Values(), force);
  if (!write_poses<Pose>(result, out) || !write_poses<Pose>(isam.calculateEstimate(), out + ".settled")) {
    std::fprintf(stderr, "gtsam_isam2: cannot write %s\n", out.c_str());
    return 1;
  }
  return 0;
}

template <class Pose>
bool write_poses(const gtsam::Values& result, const std::string& out) {
  using namespace gtsam;
  FILE* o = std::fopen(out.c_str(), "w");
  if (!o) return false;
  for (Key key : result.keys()) {
    const Pose p = result.at<Pose>(key);
    if constexpr (std::is_same_v<Pose, Pose2>) {
      std::fprintf(o, "%llu %.17g %.17g %.17g\n", static_cast<unsigned long long>(key), p.x(),
                   p.y(), p.theta());
    } else {
      const auto q = p.rotation().toQuaternion();
      std::fprintf(o, "%llu %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n",
                   static_cast<unsigned long long>(key), p.x(), p.y(), p.z(), q.x(), q.y(), q.z(),
                   q.w());
    }
  }
  std::fclose(o);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: gtsam_isam2 IN.g2o OUT [--3d] [--threshold T] [--skip N] [--order file|frame]\n");
    return 2;
  }
  bool is3d = false;
  double threshold = 0.1;
  int skip = 10;
  bool frame_order = false;
  for (int k = 3; k < argc; ++k) {
    if (!std::strcmp(argv[k], "--order") && k + 1 < argc) {
      const char* order = argv[++k];
      if (std::strcmp(order, "file") && std::strcmp(order, "frame")) {
        std::fprintf(stderr, "gtsam_isam2: --order must be file or frame, not '%s'\n", order);
        return 2;
      }
      frame_order = !std::strcmp(order, "frame");
      continue;
    }
    if (!std::strcmp(argv[k], "--3d")) is3d = true;
    else if (!std::strcmp(argv[k], "--threshold") && k + 1 < argc) threshold = std::atof(argv[++k]);
    else if (!std::strcmp(argv[k], "--skip") && k + 1 < argc) skip = std::atoi(argv[++k]);
  }
  is3d = is3d || is_3d_g2o(argv[1]);
  return is3d ? run<gtsam::Pose3>(argv[1], argv[2], true, threshold, skip, frame_order)
              : run<gtsam::Pose2>(argv[1], argv[2], false, threshold, skip, frame_order);
}
